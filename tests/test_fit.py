"""The generic training loop (shapemesh.nn.train.fit) on a toy regression, no shapes involved."""

from __future__ import annotations

import math

import pytest
import torch

from shapemesh.errors import ParameterError
from shapemesh.nn.train import FitConfig, History, fit, side_files

CPU = torch.device("cpu")


@pytest.fixture(autouse=True)
def one_thread():
    """The order of floating-point sums depends on the thread count: exact comparisons need one."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def toy(seed: int = 0, n: int = 120):
    """y = x A + b + noise: (x, y) for training and validation, and a fresh linear model."""
    g = torch.Generator().manual_seed(seed)
    A, b = torch.randn(3, 2, generator=g), torch.randn(2, generator=g)
    x = torch.randn(n, 3, generator=g)
    y = x @ A + b + 0.01 * torch.randn(n, 2, generator=g)
    torch.manual_seed(seed)
    return torch.nn.Linear(3, 2), (x[:100], y[:100]), (x[100:], y[100:])


def mse(model, x, y):
    return torch.nn.functional.mse_loss(model(x), y)


def weights(model):
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def test_loss_decreases_and_files_are_written(tmp_path):
    model, train, val = toy()
    h = fit(model, mse, train, val, FitConfig(epochs=30, batch_size=16, lr=0.05), out=tmp_path / "m.pt",
            device=CPU, progress=False)
    assert isinstance(h, History) and h.epoch == list(range(1, 31))
    assert h.train_loss[-1] < 0.01 * h.train_loss[0] and h.val_loss[-1] < 0.01 * h.val_loss[0]
    files = side_files(tmp_path / "m.pt")
    assert files["ckpt"].exists() and files["csv"].read_text() == h.csv()
    assert h.csv().splitlines()[0] == "epoch,train_loss,val_loss,lr,seconds" and len(h.csv().splitlines()) == 31


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_resume_after_an_interruption_ends_exactly_as_an_uninterrupted_run(tmp_path, schedule):
    cfg = FitConfig(epochs=6, batch_size=16, lr=0.02, schedule=schedule, warmup=0.1, seed=3)
    model, train, val = toy(1)
    whole = fit(model, mse, train, val, cfg, out=tmp_path / "a.pt", device=CPU, progress=False)
    expected = weights(model)

    class Stop(Exception):
        pass

    def stop_at_3(epoch, history):
        if epoch == 3:
            raise Stop

    model, train, val = toy(1)
    with pytest.raises(Stop):
        fit(model, mse, train, val, cfg, out=tmp_path / "b.pt", device=CPU, progress=False, on_epoch=stop_at_3)
    model, train, val = toy(1)  # a new process: fresh weights, the checkpoint has the rest
    ran = []
    resumed = fit(model, mse, train, val, cfg, out=tmp_path / "b.pt", device=CPU, progress=False, resume=True,
                  on_epoch=lambda e, h: ran.append(e))
    assert ran == [4, 5, 6]
    assert all(torch.equal(expected[k], v) for k, v in weights(model).items())
    assert resumed.train_loss == whole.train_loss and resumed.val_loss == whole.val_loss and resumed.lr == whole.lr


def halfway(seed: int = 2):
    """The toy with validation targets half the training ones: on its way there the model passes them, so the
    validation loss falls, then rises again."""
    model, train, (x, y) = toy(seed)
    return model, train, (x, 0.5 * y)


def test_keep_best_ends_with_the_best_epochs_weights(tmp_path):
    model, train, val = halfway()
    seen = {}

    def snapshot(epoch, history):
        seen[epoch] = weights(model)

    cfg = FitConfig(epochs=12, batch_size=20, lr=0.05, keep_best=True)
    h = fit(model, mse, train, val, cfg, out=tmp_path / "m.pt", device=CPU, progress=False, on_epoch=snapshot)
    best = min(range(len(h.val_loss)), key=lambda i: h.val_loss[i]) + 1
    assert h.best_epoch == best and h.best_val == min(h.val_loss)
    assert best < h.epoch[-1], "the toy must overshoot for this test to mean anything"
    assert all(torch.equal(seen[best][k], v) for k, v in weights(model).items())
    assert not torch.equal(seen[h.epoch[-1]]["weight"], model.weight)


def test_without_keep_best_the_last_epoch_stays(tmp_path):
    model, train, val = halfway()
    h = fit(model, mse, train, val, FitConfig(epochs=12, batch_size=20, lr=0.05), out=tmp_path / "m.pt",
            device=CPU, progress=False)
    assert h.best_epoch < h.epoch[-1] and math.isclose(mse(model, *val).item(), h.val_loss[-1], rel_tol=1e-6)


@pytest.mark.parametrize("bad, param", [(dict(epochs=0), "epochs"), (dict(batch_size=0), "batch_size"),
                                        (dict(lr=0.0), "lr"), (dict(lr=math.inf), "lr"),
                                        (dict(schedule="magic"), "schedule")])
def test_bad_settings_name_their_parameter(bad, param):
    with pytest.raises(ParameterError) as e:
        FitConfig(**bad).check()
    assert e.value.param == param and str(e.value).startswith(f"{param} must be")
    assert e.value.as_flag().startswith(f"--{param.replace('_', '-')} must be")


class Told:
    """fit's progress callback, recording what it is told: opened over (total, description, done), each advance."""

    def __init__(self):
        self.opened, self.advances = [], []

    def __call__(self, total, description, done=0):
        import contextlib

        self.opened.append((total, description, done))

        @contextlib.contextmanager
        def stage():
            yield lambda k=1, description=None: self.advances.append((k, description))

        return stage()


def test_fit_tells_its_progress_callback_and_draws_nothing(tmp_path, capfd):
    model, train, val = toy()
    told = Told()
    h = fit(model, mse, train, val, FitConfig(epochs=4, batch_size=50, lr=0.05), out=tmp_path / "m.pt", device=CPU,
            progress=told, title="toy")
    assert told.opened == [(4, "toy epoch 0/4", 0)]
    assert [k for k, _ in told.advances] == [1, 1, 1, 1]
    assert told.advances[-1][1] == f"toy epoch 4/4 train {h.train_loss[-1]:.3e} val {h.val_loss[-1]:.3e}"
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # the caller shows progress; the training loop prints nothing


def test_a_resumed_fit_opens_its_progress_at_the_epochs_behind_it(tmp_path):
    model, train, val = toy()
    cfg = FitConfig(epochs=5, batch_size=50, lr=0.05)

    def stop_at_2(epoch, history):
        if epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(model, mse, train, val, cfg, out=tmp_path / "m.pt", device=CPU, on_epoch=stop_at_2)
    told = Told()
    fit(model, mse, train, val, cfg, out=tmp_path / "m.pt", device=CPU, resume=True, progress=told)
    assert told.opened == [(5, "epoch 2/5", 2)] and len(told.advances) == 3
    finished = Told()  # a finished run resumed trains nothing, and shows nothing
    fit(model, mse, train, val, cfg, out=tmp_path / "m.pt", device=CPU, resume=True, progress=finished)
    assert finished.opened == []


def test_the_training_loop_imports_no_progress_drawing():
    import ast
    import inspect

    import shapemesh.nn.train as T

    imported = {n.module.split(".")[0] for n in ast.walk(ast.parse(inspect.getsource(T)))
                if isinstance(n, ast.ImportFrom) and n.module} | {
        a.name.split(".")[0] for n in ast.walk(ast.parse(inspect.getsource(T))) if isinstance(n, ast.Import)
        for a in n.names}
    assert "rich" not in imported

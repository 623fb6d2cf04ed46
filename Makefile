# shapemesh: every target uses ./.venv, created on first use.
# `make demo` and `make test` are all a fresh clone needs.

PY      := .venv/bin/python
PIP     := .venv/bin/pip
SM      := .venv/bin/shapemesh
STAMP   := .venv/.installed
DEMO    := demo-out

.PHONY: install demo test bench clean help
.DEFAULT_GOAL := help

help:
	@echo "make demo    set up .venv and run the whole pipeline on a small 4x4 case (outputs in $(DEMO)/)"
	@echo "make test    set up .venv and run the test suite"
	@echo "make install set up .venv only (puts the shapemesh command at .venv/bin/shapemesh)"
	@echo "make bench   run the benchmarks in benchmarks/ (prints figures for docs/benchmarks.md)"

.venv/bin/python:
	python3 -m venv .venv

# constraints.txt pins the tested versions (the CPU torch 2.13.0 among them);
# pyproject.toml keeps permissive ranges so GPU users keep their own torch.
$(STAMP): .venv/bin/python pyproject.toml constraints.txt
	$(PIP) install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

install: $(STAMP)
	@echo "installed: $(SM)"

test: $(STAMP)
	$(PY) -m pytest

# The whole pipeline on a small 4x4 case (a couple of minutes on 2 cores).
demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(SM) gen --size 4 -n 1000 --seed 0 -o $(DEMO)/grids4.h5
	$(SM) featurize $(DEMO)/grids4.h5
	$(SM) render $(DEMO)/grids4.h5 --count 8 -o $(DEMO)/samples.png
	$(SM) train integrator $(DEMO)/grids4.h5 -o $(DEMO)/int4.pt --recipe improved --epochs 60
	$(SM) eval $(DEMO)/grids4.h5 --model $(DEMO)/int4.pt --methods net,net+gn,gn,lm-thesis --limit 50
	$(SM) train autoencoder $(DEMO)/grids4.h5 --integrator $(DEMO)/int4.pt -o $(DEMO)/ae4.pt --epochs 40
	$(SM) integrate $(DEMO)/grids4.h5 --split val --index 0 -o $(DEMO)/a.obj
	$(SM) integrate $(DEMO)/grids4.h5 --split val --index 1 -o $(DEMO)/b.obj
	$(SM) interp $(DEMO)/a.obj $(DEMO)/b.obj --model $(DEMO)/int4.pt --steps 6 -o $(DEMO)/interp --png
	$(SM) constrain $(DEMO)/a.obj --model $(DEMO)/ae4.pt --fix-plane y=-1.1 --row 0 \
	    -o $(DEMO)/constrained.obj --report $(DEMO)/constrained.json --png $(DEMO)/constrained.png
	$(SM) info tests/data/hypar.obj
	$(SM) integrate tests/data/hypar.obj --method gn -o $(DEMO)/hypar_gn.obj
	$(SM) render tests/data/hypar.obj -o $(DEMO)/hypar.png
	@echo
	@echo "demo outputs in $(DEMO)/:"
	@ls -1 $(DEMO)

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(DEMO) .pytest_cache build *.egg-info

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
	@echo "make demo    set up .venv and run the pipeline on a small built-in case (outputs in $(DEMO)/)"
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

demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(SM) gen --size 8 -n 400 --seed 0 -o $(DEMO)/grids8.h5
	$(SM) featurize $(DEMO)/grids8.h5
	$(SM) info $(DEMO)/grids8.h5
	$(SM) render $(DEMO)/grids8.h5 --count 8 -o $(DEMO)/samples.png
	$(SM) info tests/data/hypar.obj
	$(SM) featurize tests/data/hypar.obj -o $(DEMO)/hypar.h5
	$(SM) render tests/data/hypar.obj -o $(DEMO)/hypar.png
	@echo
	@echo "demo outputs in $(DEMO)/:"
	@ls -1 $(DEMO)

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(DEMO) .pytest_cache build *.egg-info

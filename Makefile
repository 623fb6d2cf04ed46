# shapemesh: every target uses ./.venv, created on first use.
# `make demo` and `make test` are all a fresh clone needs.

PY      := .venv/bin/python
PIP     := .venv/bin/pip
SM      := .venv/bin/shapemesh
STAMP   := .venv/.installed
DEMO    := demo-out

.PHONY: install demo test test-fast bench clean help reproduce reproduce-quick reproduce-models
.DEFAULT_GOAL := help

help:
	@echo "make demo    set up .venv and run the whole pipeline on a small 4x4 case (outputs in $(DEMO)/)"
	@echo "make test    set up .venv and run the whole test suite (1145 tests: 12:39 from a fresh clone, install included, on 2 quiet cores)"
	@echo "make test-fast  the same without the tests marked slow (end-to-end runs, long trainings): 1093 tests, 1:47 on 2 quiet cores"
	@echo "make install set up .venv only (puts the shapemesh command at .venv/bin/shapemesh)"
	@echo "make bench   run the benchmarks in benchmarks/ (prints figures for docs/benchmarks.md)"
	@echo "make reproduce        the thesis's experiments at 4x4, 8x8, 16x16 -> docs/results.md (316 min measured with make -j2 on 2 cores)"
	@echo "make reproduce-quick  the same workflow, tiny (3:28 measured on 2 quiet cores; outputs in reproduce-quick/)"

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

# Every command and module keeps tests here; the slow ones (make reproduce-quick,
# two-process training, the model store's builds, long trainings) run in make test.
test-fast: $(STAMP)
	$(PY) -m pytest -m "not slow"

# The whole pipeline on a small 4x4 case (about a minute on 2 cores: 51 s measured).
demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(SM) gen --size 4 -n 1000 --seed 0 -o $(DEMO)/grids4.h5
	$(SM) featurize $(DEMO)/grids4.h5
	$(SM) render $(DEMO)/grids4.h5 --count 8 -o $(DEMO)/samples.png
	$(SM) train integrator $(DEMO)/grids4.h5 -o $(DEMO)/int4.pt --recipe improved --epochs 60 --restart
	$(SM) eval $(DEMO)/grids4.h5 --model $(DEMO)/int4.pt --methods net,net+gn,gn,lm-thesis --limit 50
	$(SM) train autoencoder $(DEMO)/grids4.h5 --integrator $(DEMO)/int4.pt -o $(DEMO)/ae4.pt --epochs 40 --restart
	$(SM) integrate $(DEMO)/grids4.h5 --split val --index 0 -o $(DEMO)/a.obj
	$(SM) integrate $(DEMO)/grids4.h5 --split val --index 1 -o $(DEMO)/b.obj
	$(SM) interp $(DEMO)/a.obj $(DEMO)/b.obj --model $(DEMO)/int4.pt --steps 6 -o $(DEMO)/interp --png
	$(SM) constrain $(DEMO)/a.obj --model $(DEMO)/ae4.pt --fix-plane y=-1.1 --row 0 \
	    -o $(DEMO)/constrained.obj --report $(DEMO)/constrained.json --png
	$(SM) info tests/data/hypar.obj
	$(SM) integrate tests/data/hypar.obj --method gn -o $(DEMO)/hypar_gn.obj
	$(SM) render tests/data/hypar.obj -o $(DEMO)/hypar.png
	@echo
	@echo "demo outputs in $(DEMO)/:"
	@ls -1 $(DEMO)

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(DEMO) reproduce-quick .pytest_cache build *.egg-info

# ---------------------------------------------------------------------------
# make reproduce: the thesis's workflow (Chapter 6) for each grid size, as
# file targets, so a re-run redoes only what is missing or out of date. Every
# step is a shapemesh command but one: the design scenarios run
# benchmarks/bench_constrain.py. `shapemesh report` (shapemesh/report.py, which
# also documents this folder's layout) writes the results page and its figures.

R          ?= reproduce
SIZES      ?= 4 8 16
COUNT      ?= 6000
VAL        ?= 200
INT_EPOCHS ?= 500
AE_EPOCHS  ?= 400
# The thesis trained its 16x16 autoencoder for 250 epochs (Figure 6.9: "after
# this point both the training and test losses increased dramatically").
AE_EPOCHS_16 ?= 250
# shapemesh's improved autoencoder recipe (the default of train autoencoder)
AE_IMPROVED_EPOCHS ?= 150
RESULTS_MD ?= docs/results.md
RESULTS    ?= docs/results
# the thesis's constraint sweeps: corner moved along x; corners (0,0) and
# (n,n) squeezed along the diagonal; column 0 (the line of constant x) onto x = c
POINT_DX   ?= -0.4 -0.2 0.2 0.4
SQUEEZE    ?= 0.1 0.2 0.3
PLANE_X    ?= -1.2 -1.1 -0.9 -0.8
# A rectangular grid beside the thesis's sizes (gen --size 12x7: 7 rows of 12
# quads): gn, the improved networks, reconstruction and the constraint sweeps.
RECT       ?= 12x7

# A failed step leaves no target behind (so the next run redoes it); training
# runs --resume, so an interrupted one continues from its checkpoint.
.DELETE_ON_ERROR:

# Every file named here, not only through a pattern, so make neither deletes
# it as intermediate nor skips remaking it when it is missing.
INPUTS := $(foreach n,$(SIZES),$(R)/grids$(n).h5 $(R)/int$(n)-thesis.pt $(R)/int$(n)-improved.pt \
              $(R)/a$(n).obj $(R)/b$(n).obj)
MODELS := $(foreach n,$(SIZES),$(R)/eval$(n).json $(R)/eval$(n)-thesis.json $(R)/ae$(n).pt $(R)/ae$(n)-thesis.pt \
              $(R)/reconstruct$(n).json $(R)/reconstruct$(n)-thesis.json)
SHAPES := $(foreach n,$(SIZES),$(R)/interp$(n)/strip.png $(R)/interp$(n)-net/strip.png \
              $(R)/interp$(n)-latent/strip.png $(R)/interp$(n)-latent-net/strip.png $(R)/constrain$(n)/done $(R)/constrain$(n)-latent/done \
              $(R)/constrain$(n)-thesis/done $(R)/scenarios$(n).json)
RECTS  := $(foreach r,$(RECT),$(R)/grids$(r).h5 $(R)/int$(r)-improved.pt $(R)/ae$(r).pt $(R)/eval$(r).json \
              $(R)/reconstruct$(r).json $(R)/a$(r).obj $(R)/constrain$(r)/done)

# One thread per job: with make -j2 two jobs share two cores, and torch's
# threads spinning against each other make every job several times slower.
# (An OMP_NUM_THREADS in the environment wins; reproduce-quick, one job at a
# time, passes the core count.)
reproduce reproduce-models: export OMP_NUM_THREADS ?= 1

reproduce: $(RESULTS_MD)
	@echo "results: $(RESULTS_MD) (figures in $(RESULTS)/); working files in $(R)/"

reproduce-models: $(MODELS) $(RECTS)

# tests/test_reproduce.py runs this (with QUICK in a temporary folder).
QUICK ?= reproduce-quick
reproduce-quick:
	OMP_NUM_THREADS=$$(nproc 2>/dev/null || echo 1) $(MAKE) --no-print-directory reproduce R=$(QUICK) SIZES=4 COUNT=300 VAL=40 INT_EPOCHS=4 AE_EPOCHS=4 AE_EPOCHS_16=4 AE_IMPROVED_EPOCHS=4 \
	    RESULTS_MD=$(QUICK)/results.md RESULTS=$(QUICK)/results POINT_DX=0.3 SQUEEZE=0.2 PLANE_X=-1.1 RECT=5x3 \
	    SCENARIO_ARGS="--quick --no-examples"

$(RESULTS_MD): $(INPUTS) $(MODELS) $(SHAPES) $(RECTS) | $(STAMP)
	$(SM) report $(R) --sizes "$(SIZES)" --rect "$(RECT)" -o $@ --figures $(RESULTS)

$(R)/grids%.h5: | $(STAMP)
	@mkdir -p $(R)
	$(SM) gen --size $* -n $(COUNT) --val $(VAL) --seed 0 -o $@
	$(SM) featurize $@

$(R)/int%-thesis.pt: $(R)/grids%.h5
	$(SM) train integrator $< -o $@ --recipe thesis --epochs $(INT_EPOCHS) --seed 0 --device cpu --resume

$(R)/int%-improved.pt: $(R)/grids%.h5
	$(SM) train integrator $< -o $@ --recipe improved --epochs $(INT_EPOCHS) --seed 0 --device cpu --resume

$(R)/ae%-thesis.pt: $(R)/grids%.h5 $(R)/int%-improved.pt
	$(SM) train autoencoder $< --integrator $(R)/int$*-improved.pt -o $@ --recipe thesis \
	    --epochs $(or $(AE_EPOCHS_$*),$(AE_EPOCHS)) --seed 0 --device cpu --resume

$(R)/ae%.pt: $(R)/grids%.h5 $(R)/int%-improved.pt
	$(SM) train autoencoder $< --integrator $(R)/int$*-improved.pt -o $@ --recipe improved \
	    --epochs $(AE_IMPROVED_EPOCHS) --seed 0 --device cpu --resume

# Every validation mesh through each learned space (encode, decode, integrate by net+gn).
$(R)/reconstruct%-thesis.json: $(R)/grids%.h5 $(R)/ae%-thesis.pt
	$(SM) reconstruct $< --model $(R)/ae$*-thesis.pt --device cpu --json $@
$(R)/reconstruct%.json: $(R)/grids%.h5 $(R)/ae%.pt
	$(SM) reconstruct $< --model $(R)/ae$*.pt --device cpu --json $@

$(R)/eval%.json: $(R)/grids%.h5 $(R)/int%-improved.pt
	$(SM) eval $< --model $(R)/int$*-improved.pt --methods net,net+gn,gn,lm-thesis --device cpu --json $@

$(R)/eval%-thesis.json: $(R)/grids%.h5 $(R)/int%-thesis.pt
	$(SM) eval $< --model $(R)/int$*-thesis.pt --methods net --device cpu --json $@

# Two validation meshes (exact, by gn) for interpolation and constraints.
$(R)/a%.obj: $(R)/grids%.h5
	$(SM) integrate $< --split val --index 0 --method gn -o $@
$(R)/b%.obj: $(R)/grids%.h5
	$(SM) integrate $< --split val --index 1 --method gn -o $@

$(R)/interp%/strip.png: $(R)/a%.obj $(R)/b%.obj $(R)/int%-improved.pt
	$(SM) interp $(R)/a$*.obj $(R)/b$*.obj --model $(R)/int$*-improved.pt --steps 6 -o $(R)/interp$* --png --device cpu

$(R)/interp%-net/strip.png: $(R)/a%.obj $(R)/b%.obj $(R)/int%-improved.pt
	$(SM) interp $(R)/a$*.obj $(R)/b$*.obj --model $(R)/int$*-improved.pt --method net --steps 6 -o $(R)/interp$*-net \
	    --png --device cpu

$(R)/interp%-latent/strip.png: $(R)/a%.obj $(R)/b%.obj $(R)/ae%.pt
	$(SM) interp $(R)/a$*.obj $(R)/b$*.obj --model $(R)/ae$*.pt --space latent --steps 6 -o $(R)/interp$*-latent \
	    --png --device cpu

$(R)/interp%-latent-net/strip.png: $(R)/a%.obj $(R)/b%.obj $(R)/ae%.pt
	$(SM) interp $(R)/a$*.obj $(R)/b$*.obj --model $(R)/ae$*.pt --space latent --method net --steps 6 \
	    -o $(R)/interp$*-latent-net --png --device cpu

# The three sweeps on validation mesh 0: $(call sweep,N,FOLDER,OPTIONS). Exit 3
# (met only by distorting) is a result to report, not a failure.
define sweep
@mkdir -p $(2)
@g=$(1); m=$${g%x*}; n=$${g#*x}; corner=$$(( (m+1)*(n+1)-1 )); set -e; ok() { s=$$?; [ $$s -eq 0 ] || [ $$s -eq 3 ]; }; \
for dx in $(POINT_DX); do \
    f=$(2)/point_dx$$dx; \
    $(SM) constrain $(R)/a$(1).obj $(3) --move-point $$corner=$$dx,0,0 \
        -o $$f.obj --report $$f.json --png || ok; \
done; \
for s in $(SQUEEZE); do \
    f=$(2)/squeeze$$s; \
    $(SM) constrain $(R)/a$(1).obj $(3) --move-point 0=$$s,$$s,0 \
        --move-point $$corner=-$$s,-$$s,0 -o $$f.obj --report $$f.json --png || ok; \
done; \
for c in $(PLANE_X); do \
    f=$(2)/plane_x$$c; \
    $(SM) constrain $(R)/a$(1).obj $(3) --fix-plane x=$$c --column 0 \
        -o $$f.obj --report $$f.json --png || ok; \
done
touch $(2)/done
endef

# The default pipeline (auto: the projection from the input, and the learned
# space where it distorts), the learned space alone (latent search, then the
# projection), and the thesis's search as it was:
# the decoded shape itself, w = 100, no free rigid motion, no projection.
$(R)/constrain%/done: $(R)/a%.obj $(R)/ae%.pt
	$(call sweep,$*,$(R)/constrain$*,--model $(R)/ae$*.pt)
$(R)/constrain%-latent/done: $(R)/a%.obj $(R)/ae%.pt
	$(call sweep,$*,$(R)/constrain$*-latent,--method latent --model $(R)/ae$*.pt)
$(R)/constrain%-thesis/done: $(R)/a%.obj $(R)/ae%-thesis.pt
	$(call sweep,$*,$(R)/constrain$*-thesis,--method latent --model $(R)/ae$*-thesis.pt --no-detail --weight 100 --motion none \
	    --no-project)

# Design scenarios in user frames, every pipeline on each (benchmarks/bench_constrain.py).
$(R)/scenarios%.json: $(R)/grids%.h5 $(R)/ae%.pt
	$(PY) benchmarks/bench_constrain.py --model $(R)/ae$*.pt --data $(R)/grids$*.h5 --json $@ $(SCENARIO_ARGS)

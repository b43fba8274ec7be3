# `make test` and `make demo` are the whole set-up on a fresh clone.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
FMCW := $(VENV)/bin/fmcw
STAMP := $(VENV)/.installed
# Real recordings for the tests (tests that need them skip when absent): the
# local copy ../shared/data when there is one; otherwise datasets are found in
# the download cache (FMCW_CACHE or ~/.cache/fmcw) that `fmcw data fetch` fills.
export FMCW_DATA ?= $(if $(wildcard ../shared/data),$(abspath ../shared/data))
export NUMBA_CACHE_DIR ?= $(abspath .numba_cache)
export MPLBACKEND ?= Agg
DEMO := demo_out

.PHONY: test check demo bench install clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[test,fftw,live,archive,tracking,ros2,rerun]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# The quick loop (under 2 minutes): everything but the tests marked slow (tests/conftest.py SLOW).
check: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# The main job end to end: a simulated two-radar capture of a person (the
# paper's set-up) through the radar chain to point clouds and pictures, then
# skeletons predicted from those clouds by the point-set model trained on the simulated
# dataset (generated once, cached), scored against the simulator's ground
# truth; two people tracked (fmcw track) with one skeleton each (pose predict --tracks); and the same
# network trained and scored on real MARS recordings.
demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(FMCW) config show
	$(FMCW) simulate --scene arms --frames 40 --seed 1 --scatterers 300 -o $(DEMO)/sim --overwrite
	$(FMCW) capture info $(DEMO)/sim/R-1/adc_data.bin --json
	$(FMCW) process $(DEMO)/sim/R-1/adc_data.bin --position-m 0,0,1 --no-peak-grouping -o $(DEMO)/r1_points.npz
	$(FMCW) process $(DEMO)/sim/R-2/adc_data.bin --position-m 0,0,1 --roll-deg -90 --no-peak-grouping -o $(DEMO)/r2_points.npz
	$(FMCW) plot $(DEMO)/sim/R-1/adc_data.bin --frame 20 --kind range-doppler -o $(DEMO)/r1_range_doppler.png
	$(FMCW) plot $(DEMO)/sim/R-1/adc_data.bin --frame 20 --kind range-azimuth -o $(DEMO)/r1_range_azimuth.png
	$(FMCW) plot $(DEMO)/sim/R-2/adc_data.bin --frame 20 --kind points --view side --position-m 0,0,1 --roll-deg -90 \
		--no-peak-grouping -o $(DEMO)/r2_points.png
	$(FMCW) plot $(DEMO)/r1_points.npz --overlay $(DEMO)/r2_points.npz --frames 20 --kind side -o $(DEMO)/both_radars_side.png
	$(FMCW) pose train --data sim --parts train --seed 0 -o $(DEMO)/pose_sim.pt
	$(FMCW) pose predict $(DEMO)/pose_sim.pt $(DEMO)/r1_points.npz --r2 $(DEMO)/r2_points.npz \
		--truth $(DEMO)/sim/skeleton.npz --figure $(DEMO)/sim_skeletons.png -o $(DEMO)/sim_skeletons.npz
	$(FMCW) simulate --scene crowd --people 2 --frames 40 --seed 2 --scatterers 300 -o $(DEMO)/crowd --overwrite
	$(FMCW) process $(DEMO)/crowd/R-1/adc_data.bin --position-m 0,0,1 --no-peak-grouping -o $(DEMO)/crowd_r1.npz
	$(FMCW) process $(DEMO)/crowd/R-2/adc_data.bin --position-m 0,0,1 --roll-deg -90 --no-peak-grouping \
		-o $(DEMO)/crowd_r2.npz
	$(FMCW) track $(DEMO)/crowd_r1.npz --r2 $(DEMO)/crowd_r2.npz --truth $(DEMO)/crowd -o $(DEMO)/crowd_tracks.npz
	$(FMCW) pose predict $(DEMO)/pose_sim.pt $(DEMO)/crowd_r1.npz --r2 $(DEMO)/crowd_r2.npz \
		--tracks $(DEMO)/crowd_tracks.npz --truth $(DEMO)/crowd/skeleton.npz -o $(DEMO)/crowd_skeletons.npz
	$(FMCW) data path mars >/dev/null 2>&1 || $(FMCW) data fetch mars
	$(FMCW) pose train --data mars --parts validate --seed 0 -o $(DEMO)/pose_mars.pt
	$(FMCW) pose evaluate $(DEMO)/pose_mars.pt --data mars --parts test --figures $(DEMO)/figures --overwrite --json
	@echo "demo: 10 s live run (two emulated radars, the model trained above); open the address below to watch"
	$(FMCW) live --model $(DEMO)/pose_sim.pt --source sim --duration-s 10 --port 8765 --record $(DEMO)/live --overwrite
	@echo "demo: outputs in $(DEMO)/"

bench: $(STAMP)
	$(FMCW) bench all --json

clean:
	rm -rf $(VENV) $(DEMO) .numba_cache

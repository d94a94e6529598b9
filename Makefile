# The two quick-start commands (see README.md): `make selftest` and `make test`.
# Both install CPU libtorch into .deps/ first (once; tools/setup-libtorch.sh).
CARGO ?= cargo

.PHONY: setup setup-gpu selftest demo stress test bench train-cascade train-world setup-cuda build-cuda test-cuda fuzz

# The CUDA build (for `--device cuda` on a machine with an NVIDIA driver): the same wheel's
# libtorch_cuda.so and its CUDA 13 libraries (about 3 GB more in .deps/), built into its own
# target folder so the CPU build stays as it is. Binary: target-cuda/release/unicalib.
CUDA_ENV = LIBTORCH=$(CURDIR)/.deps/torch-wheel/torch CARGO_TARGET_DIR=$(CURDIR)/target-cuda

setup:
	@bash tools/setup-libtorch.sh

# The GPU path's Vulkan runtime (Mesa's llvmpipe where there is no GPU); best effort.
setup-gpu:
	@bash tools/setup-gpu.sh

selftest: setup
	$(CARGO) run --release --quiet -- selftest

demo: setup
	$(CARGO) run --release --quiet -- demo

# How calibration holds up under traffic, crowds and near occluders (docs/results.md,
# "Robustness to moving objects and occlusion"): 80 frames rendered, then 160 calibrations,
# about 5 minutes on 2 cores. Results in out/eval-stress/ (report.json, error_vs_moving.png).
stress: setup
	$(CARGO) run --release --quiet -- dataset make --recipe recipes/stress.toml --out datasets/stress
	$(CARGO) run --release --quiet -- eval --flow model --data datasets/stress --protocol exp2 \
		--max-frames 10 --per-frame 2 --out out/eval-stress

# The test suite (what CI runs), with the optional GPU path so its tests run wherever a Vulkan
# device exists. First the crates that never link libtorch, before libtorch is installed (on a
# fresh clone this proves they build without it), then the network crate and the binary.
TCH_FREE = -p unicalib-core -p unicalib-sim -p unicalib-calib
test: setup-gpu
	@if $(CARGO) tree $(TCH_FREE) -e normal,build | grep -q torch; then \
		echo "unicalib-core/-sim/-calib must not depend on tch or torch-sys"; exit 1; fi
	$(CARGO) test --release $(TCH_FREE) --features unicalib-sim/gpu
	@bash tools/setup-libtorch.sh
	$(CARGO) test --release -p unicalib-net -p unicalib --features gpu

# The default cascade's whole stage chain, from scratch (resumes): the ideal-world cascade
# (tools/train-cascade.sh, about 7 hours on 2 cores), then each of its stages fine-tuned on the
# varied world (tools/train-world.sh, about 2 hours); the manifest is runs/world/cascade.toml.
train-world: train-cascade
	IDEAL_RUNS=runs/cascade bash tools/train-world.sh runs/world

# The ideal-world cascade's stage chain (weights/ideal/; tools/train-cascade.sh; resumes).
train-cascade: setup
	bash tools/train-cascade.sh runs/cascade

# The fuzzing campaign (tools/fuzz.sh; docs/hardening.md): each cargo-fuzz target for
# FUZZ_SECONDS (600) on nightly; figures in out/fuzz/summary.jsonl.
FUZZ_SECONDS ?= 600
fuzz:
	FUZZ_SECONDS=$(FUZZ_SECONDS) bash tools/fuzz.sh

bench: setup
	$(CARGO) run --release --quiet -- bench render

setup-cuda:
	@bash tools/setup-libtorch.sh --cuda

build-cuda: setup-cuda
	$(CUDA_ENV) $(CARGO) build --release

# The test suite against the CUDA libtorch; on a machine with a GPU it also runs the network,
# training and the selftest on it (tests/network.rs, on_a_cuda_device_...).
test-cuda: setup-cuda
	$(CUDA_ENV) $(CARGO) test --release -p unicalib-net -p unicalib

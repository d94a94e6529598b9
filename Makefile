# The two quick-start commands (see README.md): `make selftest` and `make test`.
# Both install CPU libtorch into .deps/ first (once; tools/setup-libtorch.sh).
CARGO ?= cargo

.PHONY: setup selftest demo test bench

setup:
	@bash tools/setup-libtorch.sh

selftest: setup
	$(CARGO) run --release --quiet -- selftest

demo: setup
	$(CARGO) run --release --quiet -- demo

test: setup
	$(CARGO) test --release

bench: setup
	$(CARGO) run --release --quiet -- bench render

# The two quick-start commands (see README.md): `make demo` and `make test`.
# Both install CPU libtorch into .deps/ first (once; tools/setup-libtorch.sh).
CARGO ?= cargo

.PHONY: setup demo test bench

setup:
	@bash tools/setup-libtorch.sh

demo: setup
	$(CARGO) run --release --quiet -- demo

test: setup
	$(CARGO) test --release

bench: setup
	$(CARGO) run --release --quiet -- bench render

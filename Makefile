# Convenience targets; the README's two commands are scripts/demo.sh and scripts/test.sh.
.PHONY: setup demo test bench samples clean
setup:
	scripts/setup.sh
demo:
	scripts/demo.sh
test:
	scripts/test.sh
bench: setup
	.venv/bin/python bench/run.py
samples: setup
	.venv/bin/python samples/generate.py synthetic
clean:
	rm -rf .venv .pytest_cache samples/*.hair.usda samples/*.hair.vdb

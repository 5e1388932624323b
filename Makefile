# The two commands of the quick start: `make demo` and `make test`.
# Both create .venv on first use and install the project into it.
# `make test` is the whole suite, as CI runs it (.ci/run); `make test-fast` leaves out the tests marked slow
# (whole-demo pipelines, the sweep, video, the browser: pyproject's pytest markers) and takes under 2 minutes.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib,sys; print(hashlib.sha256(open('pyproject.toml','rb').read()).hexdigest()[:12])")

export PREFECT_HOME := $(CURDIR)/.prefect
export PREFECT_SERVER_ANALYTICS_ENABLED := false

.PHONY: setup system demo test test-fast bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	rm -f $(VENV)/.installed-*
	touch $@

# System packages the tests use: Chromium, to load the HTML report in a real browser, and Mesa's EGL (software
# OpenGL without a screen or GPU), for `--video`.
SYSTEM_PACKAGES := chromium libegl1 libegl-mesa0 libgl1-mesa-dri
system:
	@{ command -v chromium >/dev/null 2>&1 && ldconfig -p | grep -q libEGL_mesa; } || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SYSTEM_PACKAGES) >/dev/null; \
	  else echo "$(SYSTEM_PACKAGES) cannot be installed here: the report's browser test and the video tests are skipped"; fi; }

# The whole flow on the sample demo, ending with the validation verdict and the report path.  Exit status 1
# is a plan that ran and was judged "fail" in physics (the verdict names the failed criteria): that is the
# demo's result, not a broken demo; an error (exit 2) fails make.
demo: setup
	$(BIN)/mcplan run data/raw/table_climb || [ $$? -eq 1 ]

test: setup system
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev,bench]'
	$(BIN)/python bench/run.py

clean:
	rm -rf data/processed/* .prefect .pytest_cache

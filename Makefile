PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: demo test test-wheel test-crazyflow lint venv clean gl

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	# The CPU build of torch first; a plain torch requirement would pull a multi-GB CUDA build.
	$(PY) -c "import torch" 2>/dev/null || $(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e ".[test,onnx,render,ray]"
	touch $@

# The photoreal renderer draws through OpenGL on a headless EGL context: Mesa's software rasteriser (llvmpipe).
# Installed with the system's package manager when missing (Debian/Ubuntu, as root); elsewhere install them by hand.
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
gl:
	@ldconfig -p | grep -q libEGL_mesa || [ "$$(id -u)" != 0 ] || ! command -v apt-get >/dev/null || \
		{ apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q $(GL_PACKAGES) >/dev/null; }

venv: $(VENV)/.installed

# The main job, image first, on the shipped photoreal ceiling images of E6 (what `impdiff demo` runs).
DEMO_DATA := src/impedance_diffusion/data_files
demo: venv
	$(VENV)/bin/impdiff run --image $(DEMO_DATA)/e6_photoreal_1920x1080.jpg \
		--background $(DEMO_DATA)/e6_photoreal_empty_1920x1080.jpg --camera pinhole:4.4,78 \
		--arena 3.5,3.5 --start 0.8,1.75 --goal 2.7,1.75 \
		--ground-truth src/impedance_diffusion/scenarios/paper/e6_a.yaml --out out/demo

lint: venv
	$(VENV)/bin/ruff check src tests

test: venv gl lint
	$(VENV)/bin/pytest -q

# Builds the wheel, installs it into a fresh venv (torch first, as above) and runs it from an unrelated folder.
test-wheel: venv
	$(VENV)/bin/pytest -q -m wheel tests/integration/test_wheel.py

# The crazyflow backend's suite (pytest -m crazyflow) in its own venv with the [crazyflow] extra, so JAX and
# MuJoCo stay out of the project venv; JAX on the CPU, scipy in the array API mode crazyflow needs.
CF_VENV := .venv-crazyflow

$(CF_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(CF_VENV)
	$(CF_VENV)/bin/pip install --quiet --upgrade pip
	$(CF_VENV)/bin/python -c "import torch" 2>/dev/null || $(CF_VENV)/bin/pip install --quiet torch==2.13.0
	$(CF_VENV)/bin/pip install --quiet -e ".[test,crazyflow]"
	touch $@

test-crazyflow: $(CF_VENV)/.installed
	SCIPY_ARRAY_API=1 JAX_PLATFORMS=cpu $(CF_VENV)/bin/pytest -q -m crazyflow

clean:
	rm -rf $(VENV) $(CF_VENV) out

# USV formation workspace: ROS 2 Jazzy from PyPI wheels in a venv, built with the same
# tools/setup.sh that `make test` and .ci/run use, so the image and CI cannot drift.
#   docker build --build-arg TORCH_CPU_INDEX=<PyTorch CPU wheel index> -t usv-formation .
#   docker run --rm usv-formation              # the main job: make run
#   docker run --rm usv-formation make test    # the test suite
FROM python:3.11-slim-bookworm

# System tools that tools/setup.sh checks for: cmake, C and C++ compilers, make.
RUN apt-get update \
    && apt-get install -y --no-install-recommends cmake g++ gcc make \
    && rm -rf /var/lib/apt/lists/*

# requirements.lock pins torch==2.13.0+cpu, the CPU build, which PyPI does not carry (its
# torch 2.13.0 is the CUDA build): pass the address of PyTorch's CPU wheel index, e.g.
#   docker build --build-arg TORCH_CPU_INDEX=<PyTorch CPU wheel index URL> -t usv-formation .
ARG TORCH_CPU_INDEX
ENV PIP_EXTRA_INDEX_URL=${TORCH_CPU_INDEX} \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    USV_PYTHON=/usr/local/bin/python3.11

WORKDIR /usv
COPY . .
RUN make setup

CMD ["make", "run"]

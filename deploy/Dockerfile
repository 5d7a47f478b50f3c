# The project on Ray's own image, for deploy/rayjob.yaml (KubeRay); built from the repo root:
#   docker build -f deploy/Dockerfile -t REGISTRY/mbtrpo:0.1.0 .
# The Ray version must match the RayJob's rayVersion and pyproject's ray (2.61.0 here).
FROM rayproject/ray:2.61.0-py311-cpu
COPY --chown=ray:users . /home/ray/mbtrpo
# CPU torch, pinned by constraints.txt (a plain torch resolves to a CUDA build of several GB).
RUN pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu \
        -c /home/ray/mbtrpo/constraints.txt /home/ray/mbtrpo
WORKDIR /home/ray/mbtrpo

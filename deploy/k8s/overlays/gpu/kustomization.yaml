# The learner on one GPU (nvidia.com/gpu, the NVIDIA device plugin's resource) with
# learner.device=cuda. The image must be built against a CUDA LibTorch (Debian's is CPU-only);
# name it here with `images:`.
bases:
  - ../../base
patchesStrategicMerge:
  - learner-gpu.yaml
# The paper's network instead of the base's CPU profile.
configMapGenerator:
  - name: hanabi-config
    behavior: replace
    files:
      - run.textproto

# The learner on one GPU (nvidia.com/gpu, the NVIDIA device plugin's resource) with
# learner.device=cuda. The image must be built against a CUDA LibTorch (Debian's is CPU-only);
# name it here with `images:`.
bases:
  - ../../base
patchesStrategicMerge:
  - learner-gpu.yaml

# Two CPU processes (gloo) on one machine: the multi-process code path without a GPU (used by the tests).
# `distributed_type: MULTI_GPU` makes accelerate start the processes with torchrun; without a GPU,
# gcmp-train then runs them on the CPU with the gloo backend.
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_processes: 2
num_machines: 1
machine_rank: 0
mixed_precision: "no"
dynamo_config: {}
use_cpu: false
main_training_function: main
rdzv_backend: static
same_network: true

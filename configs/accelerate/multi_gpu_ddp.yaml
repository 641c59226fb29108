# Data parallel (DDP) on all GPUs of one machine, bf16 (the paper trained on 8 A100s).
# The training config's effective_batch_size stays the same: accumulation = effective / (batch_size x processes).
# accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m gcmp.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: MULTI_GPU
num_processes: 8
num_machines: 1
machine_rank: 0
gpu_ids: all
mixed_precision: bf16
rdzv_backend: static
same_network: true
main_training_function: main
use_cpu: false
downcast_bf16: "no"

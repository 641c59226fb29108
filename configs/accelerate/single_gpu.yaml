# One GPU, bf16.  accelerate launch --config_file configs/accelerate/single_gpu.yaml -m gcmp.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: "NO"
num_processes: 1
num_machines: 1
machine_rank: 0
gpu_ids: "0"
mixed_precision: bf16
use_cpu: false
downcast_bf16: "no"
dynamo_config: {}

# Fully sharded data parallel over the GPUs of one machine, bf16; wraps each T5 block and EVA block.
# use_orig_params keeps frozen base weights and trainable LoRA/projector weights in the same module.
# accelerate launch --config_file configs/accelerate/fsdp.yaml -m gcmp.train --config ...
compute_environment: LOCAL_MACHINE
distributed_type: FSDP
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
fsdp_config:
  fsdp_version: 1
  fsdp_auto_wrap_policy: TRANSFORMER_BASED_WRAP
  fsdp_transformer_layer_cls_to_wrap: T5Block,EvaBlock
  fsdp_sharding_strategy: FULL_SHARD
  fsdp_backward_prefetch: BACKWARD_PRE
  fsdp_state_dict_type: FULL_STATE_DICT
  fsdp_offload_params: false
  fsdp_use_orig_params: true
  fsdp_sync_module_states: true
  fsdp_cpu_ram_efficient_loading: false
  fsdp_forward_prefetch: false

# The paper's GCMP: EVA-CLIP/g (frozen) -> mlp2x_gelu -> flan-t5-xl (frozen) + LoRA on q,k,v,o.
# Projector lr 3e-5, LoRA lr 1e-4, effective batch 128, 10 epochs, bf16.
# accelerate launch --config_file configs/accelerate/multi_gpu_ddp.yaml -m gcmp.train \
#   --config configs/train/paper_flant5xl.yaml data_dir=DATA output_dir=runs/paper
data_dir: ""
output_dir: runs/paper_flant5xl
seed: 0
epochs: 10
batch_size: 16              # per GPU; gradient accumulation fills the effective batch
effective_batch_size: 128
mixed_precision: auto       # bf16 on GPUs that support it
gradient_checkpointing: false
cache_vision_features: true # the encoder is frozen: compute its features once
cache_dtype: bfloat16
checkpoint_every: 1000
keep_checkpoints: 3
model:
  vision:
    name: eva_giant_patch14_clip_224
    pretrained: true         # from the local Hugging Face cache when offline (or set checkpoint_path)
    layer: -2
    freeze: true
  projector: {kind: mlp2x_gelu, layer_norm: false, freeze: false}
  lm:
    name: google/flan-t5-xl
    freeze: true
    lora: {enabled: true, r: 16, alpha: 32, dropout: 0.05, target_modules: [q, k, v, o]}
  tokenizer: null            # flan-t5-xl's own
  max_prompt_tokens: 64
  max_target_tokens: 96
data: {train_split: train, val_split: val, point_ratio: 0.2, num_workers: 4}
optim:
  lr_projector: 3.0e-5
  lr_lora: 1.0e-4
  weight_decay: 0.0
  warmup_steps: 500
  min_lr_ratio: 0.0
  max_grad_norm: 1.0
eval: {every: 1000, val_samples: 512, num_beams: 3, max_new_tokens: 64}
tracking: {log_with: [wandb, tensorboard], project: gcmp, log_every: 20}

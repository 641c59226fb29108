# The paper's GCMP path at CPU size, with nothing downloaded: a frozen timm ViT (random weights)
# -> mlp2x_gelu -> a T5 built from t5_config, frozen, with LoRA r=16 on q,k,v,o; boxes are BoxCodec
# text (x1,y1,x2,y2 on the 0-999 grid, spelled digit by digit by the offline tokenizer), decoded with
# beam search. Only the projector and the LoRA adapters train, as in paper_flant5xl.yaml.
# Nothing here is pretrained, so the learning rates are higher than the paper's; LoRA at 1e-2 learns
# far less in 200 steps and at 3e-2 diverges (every answer `none`). With 4 heads of width 16 the
# frozen decoder miscounted repeated digits ("666" -> "66"); 8 heads learn them (docs/model.md,
# "The paper's path at CPU size"; python bench/paper_shape.py).
# A test trains it on 8 pairs and checks that it gives their boxes back (tests/train/test_paper_shape.py).
# gcmp-train --config configs/train/paper_shape_cpu.yaml data_dir=DATA output_dir=runs/paper_shape_cpu
data_dir: ""
output_dir: runs/paper_shape_cpu
seed: 0
epochs: 1
max_steps: 200
batch_size: 8
effective_batch_size: 8
mixed_precision: "no"
checkpoint_every: 0
flush_denormal: true
model:
  vision:
    name: vit_tiny_patch16_224
    pretrained: false
    layer: -2
    freeze: true
    model_kwargs: {img_size: 64, patch_size: 16, depth: 3, embed_dim: 64, num_heads: 2}
  projector: {kind: mlp2x_gelu, layer_norm: false}
  lm:
    name: null
    t5_config: {d_model: 128, d_ff: 256, d_kv: 16, num_heads: 8, num_layers: 2, num_decoder_layers: 2,
                dropout_rate: 0.0, feed_forward_proj: gated-gelu}
    freeze: true
    lora: {enabled: true, r: 16, alpha: 32, dropout: 0.0, target_modules: [q, k, v, o]}
  tokenizer: null          # built from the training split's text into OUTPUT_DIR/tokenizer
  max_prompt_tokens: 48
  max_target_tokens: 96
data: {train_split: train, val_split: val, point_ratio: 0.2, num_workers: 0}
optim:
  lr_projector: 3.0e-3
  lr_lora: 2.0e-3
  weight_decay: 0.0
  warmup_steps: 10
  min_lr_ratio: 0.1
  max_grad_norm: 1.0
eval: {every: 0, val_samples: 16, num_beams: 3, max_new_tokens: 64}
tracking: {log_with: [], project: gcmp-paper-shape, log_every: 10}

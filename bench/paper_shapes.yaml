# Shapes of the paper's language model, for building it with random weights (no download):
# google/flan-t5-xl's config.json.
flan_t5_xl:
  vocab_size: 32128
  d_model: 2048
  d_ff: 5120
  d_kv: 64
  num_heads: 32
  num_layers: 24
  num_decoder_layers: 24
  feed_forward_proj: gated-gelu
  tie_word_embeddings: false   # T5 v1.1 style: no decoder output scaling (transformers 5 ties lm_head to the embedding)
  dropout_rate: 0.1
  relative_attention_num_buckets: 32
  relative_attention_max_distance: 128
  layer_norm_epsilon: 1.0e-6
  pad_token_id: 0
  eos_token_id: 1
  decoder_start_token_id: 0
# A toy stand-in for both, for `bench/gpu_paper.py --tiny` on a CPU (the suite runs it).
tiny:
  vision: {name: vit_tiny_patch16_224, model_kwargs: {img_size: 32, patch_size: 8, depth: 2, embed_dim: 32, num_heads: 2}}
  t5: {d_model: 32, d_ff: 64, d_kv: 8, num_heads: 2, num_layers: 1, num_decoder_layers: 1,
       feed_forward_proj: gated-gelu, tie_word_embeddings: false, dropout_rate: 0.0}

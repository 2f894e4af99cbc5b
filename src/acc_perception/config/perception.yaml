perception_node:
  ros__parameters:
    checkpoint: ""      # "" = the shipped default, compact_censored_v2 (or compact_censored, compact, long_range, a folder)
    device: cpu
    threads: 0          # 0 = torch default
    precision: auto     # auto: bf16 where native (AMX/AVX512-BF16, CUDA) and the model large enough; fp32; bf16
    pair_buffer: 8
    jit: true           # frozen TorchScript, members in parallel (CPU)
    fold: true          # batch norms and projections folded at load (same function, fewer operations)
    warmup_image_size: 224   # prepare for camera images this high at start (0 = first frame)
    warmup_image_width: 0    # and this wide (0 = square; acc run sets the scenario rig's size)
    image_qos: sensor_data   # best effort: matches any camera driver (acc run's lockstep sets reliable)
    idle_report_s: 1.0       # no pair processed this long while images arrive: WARN with the drop counts
    publish_log: ""          # latency measurement: estimates' publication times (acc run sets it in lockstep)

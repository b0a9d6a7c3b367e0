"""The renderer the techniques plug into: the frame configuration and its checks (frame_config),
what the frame uploads (packing), the shared passes and the recorded frame (frame.Renderer), and
moving scenes (dynamic: the upload ring; gpu_motion: the motion as a compute pass). It sits above
the techniques (it looks them up in the registry); what the techniques themselves share with it
lies below both: harness.constants and the host/GPU memory layouts, harness.layout."""

"""ONNX export of a trained expert for the G1 (BeyondMimic / motion_tracking_controller convention)."""

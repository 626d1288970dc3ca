"""Robot models: DH tables, DH-to-URDF generation, safe URDF loading, the dual-arm model."""

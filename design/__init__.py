"""Optimal output-feedback design for structures with piezoceramic sensors and actuators."""

__all__: list[str] = []

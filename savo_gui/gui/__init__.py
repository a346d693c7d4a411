"""gui layer (see docs/architecture.md)."""

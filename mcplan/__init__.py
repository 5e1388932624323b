"""mcplan: from a human climbing demonstration to a validated COMAN multi-contact plan."""

__version__ = "0.1.0"

"""asyncnav's own exception classes (bad arguments raise ValueError / TypeError instead)."""


class AsyncnavError(Exception):
    """Base class of asyncnav's domain failures."""


class CheckpointError(AsyncnavError):
    """A checkpoint that cannot be trusted: corrupt, tampered with, or of another format."""

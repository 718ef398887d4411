"""asyncnav's own exception classes (bad arguments raise ValueError / TypeError instead)."""


class AsyncnavError(Exception):
    """Base class of asyncnav's domain failures."""


class CheckpointError(AsyncnavError):
    """A checkpoint that cannot be trusted: corrupt, tampered with, or of another format."""


class PolicyFileError(CheckpointError):
    """A file that holds no policy asyncnav can load: empty, cut short, damaged, of another
    format, or a checkpoint without a policy. The message names the file, what is wrong with
    it and what a policy file is."""


class OutsideTrainingWarning(UserWarning):
    """A policy is flown in conditions (obstacle density, desired speed) outside those it was
    trained in: it runs, but what it does there was never trained or checked."""

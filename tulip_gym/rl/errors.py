"""The errors of the training library; each message names the culprit (a key, a file)."""

from __future__ import annotations

__all__ = ["ConfigError", "ArtifactError", "UntrustedArtifactError", "DamagedArtifactError"]


class ConfigError(ValueError):
    """A bad env name, config key, override, argument or run folder."""


class ArtifactError(ValueError):
    """A run artifact that cannot be used; the message names the file and why."""


class UntrustedArtifactError(ArtifactError):
    """A pickle-based file not written by this project on this machine, loaded without trust."""


class DamagedArtifactError(ArtifactError):
    """A file that does not match what was written (truncated, half-written or modified)."""

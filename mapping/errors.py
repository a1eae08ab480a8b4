"""The one exception type of the mapping layer; the service maps it to HTTP 400/413."""


class MapError(ValueError):
    """A map could not be built or loaded; the message says what and where."""

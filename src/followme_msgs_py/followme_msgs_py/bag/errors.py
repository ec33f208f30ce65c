"""The one exception type of the bag subpackage."""


class BagError(ValueError):
    """Bad bag input or output: not an mcap file, truncated file, unknown type, bad QoS YAML...

    The message is meant for a human: CLIs print it as one line and exit with code 2.
    """

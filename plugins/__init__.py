"""Built-in sephyr plugins; each module is one entry point of the ``sephyr`` group."""

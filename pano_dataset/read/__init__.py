"""The commands that read what was built: ``info``, ``verify``, ``show`` and ``convert`` (which
reads raw logs back into a dataset)."""

"""The drone model and the iris files (ama_pin.model.aerial)."""


def test_iris_files_found_where_the_distribution_lists_them():
    """iris_urdf_path gives, for both iris files, the path example-robot-data's own file list
    names (the usual-place shortcut never returns another file)."""
    import importlib.metadata
    from pathlib import Path

    from ama_pin.model.aerial import iris_urdf_path

    dist = importlib.metadata.distribution("example-robot-data")
    for filename in ("iris.urdf", "iris_simple.urdf"):
        listed = [Path(dist.locate_file(f)) for f in dist.files
                  if f.name == filename and "iris_description" in f.parts]
        assert iris_urdf_path(filename) in listed

"""URDF import: read (reader), group into bodies (tree), draw (geometry), size the servos
(servos), write (importer), prove against an independent reader (proof)."""

from freefloat.validation.model.urdf.importer import ImportReport, import_urdf

__all__ = ["ImportReport", "import_urdf"]

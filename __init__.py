"""rv-parcellation: volumetric parcellation of the cardiac right ventricle.

Outside Blender this package is ``rv_parcellation`` (``pip install``); inside Blender it is the extension
``bl_ext.<repository>.rv_parcellation``. The numerics live in :mod:`.core` (no Blender dependency);
:mod:`.rv_addon` is the Blender user interface and is imported only by :func:`register`.
"""


def register():
    from . import rv_addon

    rv_addon.register()


def unregister():
    from . import rv_addon

    rv_addon.unregister()

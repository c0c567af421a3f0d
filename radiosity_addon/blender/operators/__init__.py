"""One module per operator; ``classes`` lists them in registration order."""

from .bake import RADIOSITY_OT_bake

classes = (RADIOSITY_OT_bake,)

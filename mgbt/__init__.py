"""mgbt: grasp planning for tables where rigid objects and towels lie mixed.

Implements Wang et al., "Object grasping planning for the situation when soft and
rigid objects are mixed together": rotated-box detection on Green-Blue-Depth, towel
grasps on wrinkles with covered objects excluded, rigid PCA grasps with finger-box
collision counts, and the rotate-90 and push fallbacks, driven by a behaviour tree.
"""

__version__ = "0.1.0"

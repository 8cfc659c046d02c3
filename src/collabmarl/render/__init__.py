"""Behaviour videos (paper Figure 1): VMAS frames with coalition colours, trails, returns and
structural-entropy communities, written as GIF and MP4 with PyAV and Pillow (no torchvision).

Modules, bottom up: ``video`` (writing and reading GIF/MP4), ``draw`` (colours, VMAS overlay
geometry, captions, 3D side views), ``episodes`` (rolling out a policy and rendering each
step), ``compare`` (side-by-side panels), ``cli`` (``collab render``). This package's
``__init__`` imports nothing, so that the experiment side can use ``video`` alone.
"""

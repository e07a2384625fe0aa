"""Seeing a handover in 3D: the arm, the object, the person's hand and the forces.

Only :mod:`handover.view.scene`, :mod:`handover.view.panel` and :mod:`handover.view.server`
import viser (the optional ``view`` extra); the shapes, the frames a viewer shows and the live
feed are plain Python that the recorder and the loop use without it.
"""

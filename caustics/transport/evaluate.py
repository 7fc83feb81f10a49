"""Surface frames on the GPU: a tile's temporal spectra, uploaded once, summed per frame.

A bake holds each tile as its spectra at the kept temporal harmonics
(:class:`caustics.water.kernel.FieldSpectrum`).  :class:`SurfaceEvaluator` uploads
them once per tile, as an RGB32F texture array (re and im of height, grad_x,
grad_y per vertex and harmonic), and evaluates each frame's harmonic sum in a
vertex shader (``glsl/transport/evaluate.vert``) captured by transform feedback straight
into the vertex buffer that ``glsl/transport/refract.vert`` reads as ``in_surface``.

Why transform feedback into the buffer rather than summing inside refract.vert:
the frame is evaluated once, however many channel passes, coverage variants
(geometry shader or vertex pulling) and wall passes then read it; refract.vert
keeps its inputs, so every pass that includes it and the pool's
``CausticRenderer.render`` of numpy arrays work unchanged; and an indexed draw
may run the vertex shader more than once per vertex, the sum (2H texture
fetches) being its most expensive part.

Precision (float32 here against the float64 :meth:`FieldSpectrum.frame`)
------------------------------------------------------------------------
Let u = 2^-24 (float32 unit roundoff), w_h the irfft weight (2/T, 1/T at
Nyquist) and ``B(v) = sum_h w_h |S_h(v)|`` (:meth:`FieldSpectrum.bound`), a
bound on the output's magnitude at vertex v at every time.

* The phase is exact: k = (m f) mod T in integers, angle 2 pi k / T, cos and
  sin and the weight in float64 on the CPU; each weighted phasor component is
  then rounded once to float32, relative error <= u.  (No GLSL sin/cos, whose
  guaranteed accuracy is only 2^-11 absolute.)
* Re and Im of every S_h are rounded once to float32, relative error <= u.
* The shader adds 2H products in float32 (GLSL's + and * are correctly
  rounded; a fused multiply-add only removes roundings).  The standard bound
  for a sum of n rounded products of rounded inputs gives
  ``|gpu - exact| <= gamma_{2H+2} sum_h w_h (|Re S_h| + |Im S_h|)
  <= gamma_{2H+2} sqrt(2) B(v)``, with gamma_n = n u / (1 - n u).
* The numpy path's own float64 error is ~1e-16 B(v), negligible; before this
  module it rounded its result to float32 for the vertex buffer (u |value| <=
  u B(v)).  So GPU against the old float32 inputs: <= (gamma_{2H+2} sqrt 2 + u) B(v),
  about 2e-6 B(v) for the default bake's 9 harmonics (measured: 2.4e-7 B(v)).

:func:`float32_error_bound` is this bound; tests/test_evaluate.py checks it.
The floor moves a ray by about depth x (1 - 1/n) per unit of slope error, so a
vertex's image moves by < 1e-4 pixels and a map changes by float32 noise.
Equal spectra give bit-equal sums (same shader, same inputs, same order), so
the borders that neighbouring tiles share stay identical.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from caustics.core.errors import CausticsError
from caustics.gl import shaders
from caustics.water.kernel import FieldSpectrum
from caustics.water.waves import FIRST_ORDER

UNIT_ROUNDOFF = 2.0 ** -24


def float32_error_bound(spectrum: FieldSpectrum) -> dict[str, np.ndarray]:
    """Per output and vertex, the bound stated in the module docstring on
    ``|GPU frame - FieldSpectrum.frame|`` (the output's units), float64 ``(R, C)``."""
    n = 2 * len(spectrum.harmonics) + 2
    gamma = n * UNIT_ROUNDOFF / (1 - n * UNIT_ROUNDOFF)
    return {name: (gamma * math.sqrt(2) + UNIT_ROUNDOFF) * spectrum.bound({name: 1.0})
            for name in FIRST_ORDER}


def texture_layout(spectrum: FieldSpectrum) -> np.ndarray:
    """The spectra as the shader reads them: float32 ``(H, R, C, 2, 3)``, [h, row, col]
    holding (re, im) of (height, grad_x, grad_y)."""
    parts = [np.stack([spectrum.spectra[name].real, spectrum.spectra[name].imag], -1)
             for name in FIRST_ORDER]
    return np.stack(parts, -1).astype("f4")


class SurfaceEvaluator:
    """Evaluates frames of one (rows+1) x (cols+1) vertex grid's spectra on one context.

    :meth:`load` uploads a tile's spectra (once per tile); :meth:`evaluate` writes
    frame f's (height, grad_x, grad_y) float32 per vertex into a buffer.
    """

    def __init__(self, ctx: moderngl.Context, rows: int, cols: int) -> None:
        self.ctx, self.rows, self.cols = ctx, rows, cols
        self.prog = shaders.program(ctx, "transport/evaluate.vert", None, varyings=["out_surface"])
        self.vao = ctx.vertex_array(self.prog, [])
        # Drawing needs a complete framebuffer even with rasterisation off, and a
        # surfaceless context's default one is not.
        self._color = ctx.renderbuffer((1, 1), 1, dtype="f1")
        self._fbo = ctx.framebuffer(color_attachments=[self._color])
        self._spectra: moderngl.TextureArray | None = None
        self._phasors: moderngl.Texture | None = None
        self._spectrum: FieldSpectrum | None = None

    def load(self, spectrum: FieldSpectrum) -> None:
        """Upload ``spectrum`` (its spectra must be (rows+1, cols+1) per harmonic)."""
        data = texture_layout(spectrum)
        harmonics, rows, cols = data.shape[:3]
        if (rows, cols) != (self.rows + 1, self.cols + 1):
            raise ValueError(f"spectra of {rows}x{cols} vertices for a "
                             f"{self.rows + 1}x{self.cols + 1} grid")
        size = (2 * cols, rows, harmonics)
        if self._spectra is None or self._spectra.size != size:
            self._check_limits(size)
            self._release_textures()
            self._spectra = self.ctx.texture_array(size, 3, dtype="f4")
            self._phasors = self.ctx.texture((harmonics, 1), 2, dtype="f4")
            for texture in (self._spectra, self._phasors):
                texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._spectra.write(data.tobytes())
        self._spectrum = spectrum

    def evaluate(self, frame: int, target: moderngl.Buffer) -> None:
        """Write frame ``frame`` of the loaded spectra into ``target``: (height m,
        dh/dx, dh/dy) float32 per vertex, row by row (refract.vert's in_surface)."""
        if self._spectrum is None:
            raise RuntimeError("load a spectrum before evaluating its frames")
        cos, sin = self._spectrum.phasors(frame)
        self._phasors.write(np.stack([cos, sin], -1).astype("f4").tobytes())
        self._spectra.use(0)
        self._phasors.use(1)
        shaders.set_uniforms(self.prog, {"u_spectra": 0, "u_phasors": 1,
                                         "u_columns": self.cols + 1})
        self._fbo.use()
        self.vao.transform(target, moderngl.POINTS, vertices=(self.rows + 1) * (self.cols + 1))

    def _check_limits(self, size: tuple[int, int, int]) -> None:
        side, layers = self.ctx.info["GL_MAX_TEXTURE_SIZE"], \
            self.ctx.info["GL_MAX_ARRAY_TEXTURE_LAYERS"]
        if max(size[:2]) > side or size[2] > layers:
            raise CausticsError(f"a tile's spectra ({size[0] // 2}x{size[1]} vertices, "
                                f"{size[2]} harmonics) exceed this GL's textures "
                                f"({side} a side, {layers} layers): lower --tile-res, or "
                                "--frames or --loop-seconds (which set the harmonics)")

    def _release_textures(self) -> None:
        for texture in (self._spectra, self._phasors):
            if texture is not None:
                texture.release()

    def release(self) -> None:
        """Free the GL objects."""
        self._release_textures()
        for obj in (self.vao, self.prog, self._fbo, self._color):
            obj.release()

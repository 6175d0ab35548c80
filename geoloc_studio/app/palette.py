"""Every colour the studio's pictures use, one meaning each, for dark and light themes.

The map, the strip, the donut and the time bar are drawn cell by cell (not by Textual's CSS),
so they take their colours from a :class:`Palette`: the theme's own background and text, and
fixed colours for the meanings (GNSS, visual, cursor, ...) picked from the xterm 256-colour
cube, so that a terminal without true colour shows each meaning as its own colour (the brown
horizon mask used to turn into the grey of "no DSM"; orange meant three things).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

RGB = tuple[int, int, int]


def hex_rgb(col: str) -> RGB:
    col = col.lstrip("#")
    return int(col[0:2], 16), int(col[2:4], 16), int(col[4:6], 16)


def rgb_hex(rgb: RGB) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


@dataclass(frozen=True)
class Palette:
    dark: bool
    # the theme's: what the pictures stand on and are written with
    background: RGB
    text: RGB
    muted: RGB
    grid: RGB
    # the map
    no_data: RGB  # outside the DSM
    ground: RGB  # open ground
    low: RGB  # a 2 m building ...
    high: RGB  # ... up to a 40 m one
    # meanings (the ones a legend names; one colour each, distinct in 256 colours)
    gnss: RGB
    visual: RGB
    unknown: RGB  # not forecast / unknown (route), blocked (donut tracks)
    cursor: RGB
    threshold: RGB  # the minimum for a fix (strip)
    mean: RGB  # mean usable satellites (strip)
    worst: RGB  # worst-epoch usable satellites (strip; the visual colour below the minimum)
    sky: RGB
    mask: RGB  # the horizon mask
    no_dsm: RGB  # sky directions the DSM does not cover
    track: dict = field(default_factory=dict)  # GNSS fix status -> colour (-1 none, 0 single, 1 float, 2 RTK)
    constellations: dict = field(default_factory=dict)
    # shades of the meanings above (backgrounds of the strip, the time bar)
    visual_shade: RGB = (95, 0, 0)
    visual_shade_sel: RGB = (135, 0, 0)
    gnss_shade: RGB = (0, 95, 0)
    gnss_shade_sel: RGB = (0, 135, 0)

    def meanings(self) -> dict[str, RGB]:
        """Each colour a legend explains, by name (the test of 'one meaning per colour')."""
        out = {k: getattr(self, k) for k in ("gnss", "visual", "unknown", "cursor", "threshold", "mean", "worst",
                                             "sky", "mask", "no_dsm")}
        out |= {f"track {k}": v for k, v in self.track.items()}
        out |= {f"constellation {k}": v for k, v in self.constellations.items()}
        return out

    def constellation(self, name: str) -> RGB:
        return self.constellations.get(str(name).lower(), self.muted)


TRACK_NAMES = {-1: "none", 0: "single", 1: "float", 2: "RTK"}

DARK = Palette(
    dark=True,
    background=(12, 14, 18), text=(235, 235, 235), muted=(140, 140, 140), grid=(95, 105, 120),
    no_data=(0, 0, 0), ground=(22, 27, 26), low=(58, 62, 72), high=(125, 130, 145),
    gnss=(0, 175, 95), visual=(215, 0, 0), unknown=(138, 138, 138), cursor=(255, 215, 0),
    threshold=(215, 215, 215), mean=(95, 175, 255), worst=(255, 95, 215),
    sky=(0, 0, 95), mask=(135, 95, 0), no_dsm=(78, 78, 78),
    track={-1: (255, 255, 255), 0: (215, 175, 135), 1: (175, 175, 255), 2: (0, 255, 255)},
    constellations={"gps": (0, 135, 255), "galileo": (175, 95, 255), "glonass": (255, 135, 0),
                    "beidou": (0, 215, 175), "qzss": (215, 255, 95)},
)

LIGHT = Palette(
    dark=False,
    background=(250, 250, 250), text=(28, 28, 28), muted=(98, 98, 98), grid=(150, 150, 160),
    no_data=(255, 255, 255), ground=(238, 238, 238), low=(198, 198, 204), high=(110, 112, 125),
    gnss=(0, 135, 0), visual=(215, 0, 0), unknown=(128, 128, 128), cursor=(175, 0, 175),
    threshold=(68, 68, 68), mean=(0, 95, 215), worst=(215, 95, 0),
    sky=(175, 215, 255), mask=(175, 135, 95), no_dsm=(208, 208, 208),
    track={-1: (0, 0, 0), 0: (175, 95, 0), 1: (135, 95, 215), 2: (0, 135, 175)},
    constellations={"gps": (0, 0, 215), "galileo": (135, 0, 215), "glonass": (215, 0, 95),
                    "beidou": (0, 135, 95), "qzss": (135, 135, 0)},
    visual_shade=(255, 175, 175), visual_shade_sel=(255, 135, 135),
    gnss_shade=(175, 255, 175), gnss_shade_sel=(135, 215, 135),
)


def palette_for(dark: bool, variables: dict[str, str] | None = None) -> Palette:
    """The palette of a theme: dark or light meanings on the theme's own background and text."""
    base = DARK if dark else LIGHT
    if not variables:
        return base
    from textual.color import Color

    def rgb(name: str, fallback: RGB) -> RGB:
        try:
            c = Color.parse(variables[name])
        except (KeyError, ValueError, TypeError):
            return fallback
        return (c.r, c.g, c.b)

    return replace(base, background=rgb("background", base.background), text=rgb("foreground", base.text),
                   muted=rgb("foreground-muted", base.muted))


def downgraded(rgb: RGB) -> int:
    """The xterm 256-colour index a terminal without true colour shows for ``rgb`` (as Rich picks it)."""
    from rich.color import Color, ColorSystem

    return Color.from_rgb(*rgb).downgrade(ColorSystem.EIGHT_BIT).number


def markup(rgb: RGB) -> str:
    """A Rich/Textual markup colour for legends."""
    return rgb_hex(rgb)

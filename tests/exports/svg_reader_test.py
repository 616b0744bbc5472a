#!/usr/bin/env python3
# Parses a job's SVG pictures as XML (xml.etree) and checks what a reader
# needs to read them:
#
#   svg_reader_test.py DIR...
#
#   - convergence.svg, trackway.svg, space*.svg: an x and a y axis, each with
#     at least two ticks whose labels are numbers on a 1-2-5 step (or powers
#     of ten on a logarithmic axis), placed linearly (or logarithmically) in
#     their value, and a title naming the unit ("(cm)", "fitness");
#   - key_poses.svg and trackway.svg: a scale bar whose label ("50 cm", "2 m")
#     matches its drawn length (against the axes' ticks where there are any);
#   - a legend in key_poses.svg, trackway.svg and convergence.svg; the
#     quadruped's names all four limbs.
# Exits non-zero (an exception) on any failure.
import math
import os
import re
import sys
import xml.etree.ElementTree as ET

NS = "{http://www.w3.org/2000/svg}"


def is_nice_step(step):
    e = math.floor(math.log10(step) + 1e-9)
    m = step / 10 ** e
    return any(abs(m - c) < 1e-6 for c in (1, 2, 5, 10))


def ticks(axis):
    out = []
    for t in axis.iter(NS + "g"):
        if t.get("class") != "tick":
            continue
        line, text = t.find(NS + "line"), t.find(NS + "text")
        out.append((float(text.text), float(line.get("x1")), float(line.get("y1"))))
    return out


def check_axis(axis, which, log):
    t = ticks(axis)
    assert len(t) >= 2, "%s axis: %d ticks" % (which, len(t))
    values = [v for v, _, _ in t]
    pos = [x if which == "x" else y for _, x, y in t]
    if log:
        assert all(v > 0 and abs(math.log10(v) - round(math.log10(v))) < 1e-9 or
                   any(abs(v / 10 ** math.floor(math.log10(v)) - m) < 1e-9 for m in (2, 5)) for v in values), values
        keys = [math.log10(v) for v in values]
    else:
        steps = [b - a for a, b in zip(values, values[1:])]
        assert all(abs(s - steps[0]) < 1e-6 * max(1, abs(steps[0])) for s in steps), "%s ticks unevenly spaced: %s" % (which, values)
        assert is_nice_step(steps[0]), "%s tick step %g is not 1, 2 or 5 x 10^k" % (which, steps[0])
        for v in values:
            assert abs(v / steps[0] - round(v / steps[0])) < 1e-6, "%s tick %g is not a multiple of the step" % (which, v)
        keys = values
    # Pixel positions are an affine function of the value (or its log).
    scale = (pos[-1] - pos[0]) / (keys[-1] - keys[0])
    for k, p in zip(keys, pos):
        assert abs(pos[0] + scale * (k - keys[0]) - p) < 0.2, "%s tick %g misplaced" % (which, k)
    title = [e for e in axis.iter(NS + "text") if e.get("class") == "title"]
    assert title and title[0].text, "%s axis has no title" % which
    return scale, title[0].text


def axes(root):
    found = {}
    for g in root.iter(NS + "g"):
        cls = g.get("class") or ""
        if cls.startswith("axis "):
            found[cls.split()[1]] = g
    assert set(found) == {"x", "y"}, "axes found: %s" % sorted(found)
    return found


def scale_bar(root):
    bars = [g for g in root.iter(NS + "g") if g.get("class") == "scale-bar"]
    assert len(bars) == 1, "%d scale bars" % len(bars)
    d = bars[0].find(NS + "path").get("d").split()
    width_px = float(d[d.index("h") + 1])
    m = re.fullmatch(r"(\d+(?:\.\d+)?) (cm|m)", bars[0].find(NS + "text").text)
    assert m, "scale bar label %r" % bars[0].find(NS + "text").text
    cm = float(m.group(1)) * (100 if m.group(2) == "m" else 1)
    assert is_nice_step(cm), "scale bar of %g cm" % cm
    return cm, width_px


def legend(root):
    legends = [g for g in root.iter(NS + "g") if g.get("class") == "legend"]
    assert legends, "no legend"
    return [t.text for t in legends[0].iter(NS + "text")]


def check_map(root, what):
    """A plan in cm (space, trackway): both axes in cm at one scale, and a scale
    bar as long as the axes say."""
    a = axes(root)
    sx, xt = check_axis(a["x"], "x", False)
    sy, yt = check_axis(a["y"], "y", False)
    assert "(cm)" in xt and "(cm)" in yt, (xt, yt)
    assert abs(abs(sx) - abs(sy)) < 1e-3 * abs(sx), "%s: unequal scales %g %g" % (what, sx, sy)
    cm, px = scale_bar(root)
    assert abs(px - cm * abs(sx)) < 0.5, "%s: scale bar %g cm drawn %g px, axis %g px/cm" % (what, cm, px, sx)


def check_dir(d):
    names = sorted(f for f in os.listdir(d) if f.endswith(".svg"))
    quad = "space_fore.svg" in names
    for name in names:
        root = ET.parse(os.path.join(d, name)).getroot()
        assert root.tag == NS + "svg", name
        if name == "convergence.svg":
            a = axes(root)
            log = "logarithmic" in "".join(a["x"].itertext())
            _, xt = check_axis(a["x"], "x", log)
            _, yt = check_axis(a["y"], "y", False)
            assert "iteration" in xt and "fitness" in yt, (xt, yt)
            assert len(legend(root)) == 2
        if name.startswith("space"):
            check_map(root, "space")
        if name == "trackway.svg":
            check_map(root, "trackway")
            labels = legend(root)
            if quad:
                for limb in ("hind right", "hind left", "fore right", "fore left"):
                    assert any(limb in l for l in labels), "trackway legend lacks %s: %s" % (limb, labels)
        if name == "key_poses.svg":
            cm, px = scale_bar(root)
            assert px > 10, "key poses scale bar %g px" % px
            labels = legend(root)
            want = ("hind right", "hind left", "fore right", "fore left") if quad else ("right", "left")
            for limb in want:
                assert any(limb in l for l in labels), "key poses legend lacks %s: %s" % (limb, labels)
    print("%s: %d SVG pictures read" % (d, len(names)))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: svg_reader_test.py DIR...")
    for d in sys.argv[1:]:
        check_dir(d)

#!/usr/bin/env python3
"""Paper 5.2: the SPH port pressure against the Darcy field sampled where SPH measures it.

`resinflow run` of an SPH deck reports at a port the mean pressure of the fluid particles with
r0 <= r <= r0 + 2h (`Simulation::inlet_pressures`); a Darcy run reports the pressure at the port
wall. This script reads the particle frames of an SPH run and the frames of a Darcy run of the
same deck (binary VTU, UInt64 headers, no compression) and, at each SPH frame time, samples the
Darcy field of the nearest Darcy frame in time at the band's particles (linear in the triangle
holding the particle), so the two are compared at the same points.

    python3 docs/analysis/port_band_vs_darcy.py SPH_OUT DARCY_OUT CX CY R0
"""
import base64, re, struct, sys, math

def arrays(path):
    text = open(path).read()
    out = {}
    for m in re.finditer(r'<DataArray type="(\w+)" Name="(\w+)" NumberOfComponents="(\d+)" format="binary">\s*([^<]*)</DataArray>', text):
        typ, name, nc, data = m.group(1), m.group(2), int(m.group(3)), m.group(4).strip()
        raw = base64.b64decode(data)
        nbytes = struct.unpack('<Q', raw[:8])[0]
        body = raw[8:8 + nbytes]
        fmt = {'Float64': 'd', 'Int32': 'i', 'Int64': 'q', 'UInt8': 'B'}[typ]
        size = struct.calcsize(fmt)
        vals = struct.unpack('<%d%s' % (nbytes // size, fmt), body)
        out[name] = (vals, nc)
    return out

def frames(out_dir):
    pvd = open(out_dir + '/case.pvd').read()
    return [(float(t), out_dir + '/' + f) for t, f in re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', pvd)]

def main():
    sph_dir, darcy_dir, cx, cy, r0 = sys.argv[1], sys.argv[2], *map(float, sys.argv[3:6])
    darcy = frames(darcy_dir)
    print('t_sph   n_band  p_sph_band  p_darcy_at_band  ratio   p_darcy_at_wall(ring r0)')
    for t, f in frames(sph_dir):
        if t < 0.45:
            continue
        a = arrays(f)
        pts, _ = a['Points']; p, _ = a['pressure']; kind, _ = a['kind']; h, _ = a['smoothing_length']
        band = []
        for i in range(len(p)):
            if kind[i] != 0:
                continue
            x, y = pts[3 * i] - cx, pts[3 * i + 1] - cy
            r = math.hypot(x, y)
            if r0 <= r <= r0 + 2.0 * h[i]:
                band.append((pts[3 * i], pts[3 * i + 1], p[i]))
        td, fd = min(darcy, key=lambda d: abs(d[0] - t))
        d = arrays(fd)
        dp_, _ = d['Points']; dpr, _ = d['pressure']; conn, _ = d['connectivity']; off, _ = d['offsets']
        # triangles near the port (bounding test), then barycentric interpolation
        tris = []
        start = 0
        for o in off:
            c = conn[start:o]; start = o
            if len(c) != 3:
                continue
            xs = [dp_[3 * k] for k in c]; ys = [dp_[3 * k + 1] for k in c]
            if min(math.hypot(xs[j] - cx, ys[j] - cy) for j in range(3)) < r0 + 0.01:
                tris.append(c)
        def sample(x, y):
            for c in tris:
                (x1, y1), (x2, y2), (x3, y3) = [(dp_[3 * k], dp_[3 * k + 1]) for k in c]
                det = (y2 - y3) * (x1 - x3) + (x3 - x2) * (y1 - y3)
                if det == 0:
                    continue
                l1 = ((y2 - y3) * (x - x3) + (x3 - x2) * (y - y3)) / det
                l2 = ((y3 - y1) * (x - x3) + (x1 - x3) * (y - y3)) / det
                l3 = 1 - l1 - l2
                if min(l1, l2, l3) >= -1e-9:
                    return l1 * dpr[c[0]] + l2 * dpr[c[1]] + l3 * dpr[c[2]]
            return None
        vals = [(s, q) for (x, y, q) in band for s in [sample(x, y)] if s is not None]
        ring = [sample(cx + r0 * 1.0001 * math.cos(2 * math.pi * k / 72), cy + r0 * 1.0001 * math.sin(2 * math.pi * k / 72)) for k in range(72)]
        ring = [v for v in ring if v is not None]
        ps = sum(q for _, q in vals) / len(vals); pd = sum(s for s, _ in vals) / len(vals)
        print('%.3f  %5d  %9.1f  %9.1f (t %.3f)  %.3f  %9.1f' % (t, len(vals), ps, pd, td, ps / pd, sum(ring) / len(ring)))

main()

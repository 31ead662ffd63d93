"""How far dense-track alignments land from the true correspondence.

Usage: python3 scripts/track_alignment_error.py CAPTURE WORKDIR A B [SHIFT [PYR]]
CAPTURE: a generated capture (gt/depth, gt/cameras_true.json or cameras.json);
WORKDIR: its `coarse` work directory (mvs/depth: the matched depth);
A, B: camera indices. Samples every 6th pixel of A inside its eroded mask,
starts SHIFT px off (normal per axis, 1 by default: what a calibration error
does locally; PYR 1: the translations are aligned on the half-size images
first) and prints, per
alignment (affine from the depth's local plane, as OpenCV's ECC; every patch
pixel by the true, the matched or the smoothed matched depth and one
translation), the error percentiles in pixels; for the translations also
`bias` (the error along the start's offset: > 0 where the alignment stops
short of the truth) and `far` (the share more than 0.5 px off). Needs numpy
and OpenCV.
"""
import sys, os, json
import numpy as np, cv2


def load_rig(p):
    cams = json.load(open(p))['cameras']
    return [dict(name=c['name'], K=np.array(c['K']), R=np.array(c['R']),
                 t=np.array(c['t'])) for c in cams]


def project(c, X):
    Y = X @ c['R'].T + c['t']
    u = Y @ c['K'].T
    return u[:, :2] / u[:, 2:3]

SIG = float(sys.argv[5]) if len(sys.argv) > 5 else 1.0; cap = sys.argv[1]; work = sys.argv[2]; a, b = int(sys.argv[3]), int(sys.argv[4])
true = load_rig(f'{cap}/gt/cameras_true.json' if os.path.exists(f'{cap}/gt/cameras_true.json') else f'{cap}/cameras.json')
names = [c['name'] for c in true]
def img(i): return cv2.cvtColor(cv2.imread(f'{cap}/images/{names[i]}.png'), cv2.COLOR_BGR2GRAY).astype(np.float64)
GA, GB = img(a), img(b)
da = cv2.imread(f'{cap}/gt/depth/{names[a]}.tiff', cv2.IMREAD_UNCHANGED)
db = cv2.imread(f'{cap}/gt/depth/{names[b]}.tiff', cv2.IMREAD_UNCHANGED)
dm = cv2.imread(f'{work}/mvs/depth/{names[a]}.tiff', cv2.IMREAD_UNCHANGED)  # matched, consistent
ma = cv2.erode(cv2.imread(f'{cap}/masks/{names[a]}.png', 0), None, iterations=4)
def unproj(c, p, d):
    p = np.atleast_2d(p); d = np.atleast_1d(d)
    rays = np.c_[p, np.ones(len(p))] @ np.linalg.inv(c['K']).T
    return (rays * d[:, None] - c['t']) @ c['R']
rng = np.random.default_rng(0)
ys, xs = np.nonzero(ma[::6, ::6]); ys *= 6; xs *= 6
sel = rng.choice(len(xs), min(1500, len(xs)), replace=False)
h = 7
uu, vv = np.meshgrid(np.arange(-h, h+1), np.arange(-h, h+1)); uu = uu.ravel(); vv = vv.ravel()
def bil(I, x, y):
    x0 = np.floor(x).astype(int); y0 = np.floor(y).astype(int); fx = x - x0; fy = y - y0
    return (1-fy)*((1-fx)*I[y0,x0] + fx*I[y0,x0+1]) + fy*((1-fx)*I[y0+1,x0] + fx*I[y0+1,x0+1])
gxB = np.zeros_like(GB); gyB = np.zeros_like(GB); gxB[:,1:-1] = 0.5*(GB[:,2:]-GB[:,:-2]); gyB[1:-1] = 0.5*(GB[2:]-GB[:-2])
def align_trans(T, px, py, its=30, G=None, t0=None):
    global GB, gxB, gyB
    if G is not None: GB_, gx_, gy_ = GB, gxB, gyB; GB, gxB, gyB = G
    try:
        return _align(T, px, py, its, t0)
    finally:
        if G is not None: GB, gxB, gyB = GB_, gx_, gy_
def _align(T, px, py, its, t0):
    Tz = T - T.mean(); t = np.zeros(2) if t0 is None else t0.copy()
    for _ in range(its):
        x = px + t[0]; y = py + t[1]
        if x.min() < 1 or y.min() < 1 or x.max() > GB.shape[1]-3 or y.max() > GB.shape[0]-3: return None, 0
        I = bil(GB, x, y); g = np.c_[bil(gxB, x, y), bil(gyB, x, y)]
        Iz = I - I.mean(); gz = g - g.mean(0)
        rho = (Iz @ Tz) / np.sqrt((Iz @ Iz) * (Tz @ Tz))
        gain = np.sqrt((Tz @ Tz) / (Iz @ Iz))
        H = gz.T @ gz; d = -np.linalg.solve(H, gz.T @ (Iz - Tz / gain))
        t += d
        if np.linalg.norm(d) < 1e-3: break
    return t, rho
PYR = int(sys.argv[6]) if len(sys.argv) > 6 else 0
GA1 = cv2.pyrDown(GA); GB1 = cv2.pyrDown(GB)
gxB1 = np.zeros_like(GB1); gyB1 = np.zeros_like(GB1); gxB1[:,1:-1] = 0.5*(GB1[:,2:]-GB1[:,:-2]); gyB1[1:-1] = 0.5*(GB1[2:]-GB1[:-2])
crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-4)
import collections
res = collections.defaultdict(list)
validm = (dm > 0).astype(np.float64); dms = cv2.GaussianBlur(dm.astype(np.float64) * validm, (0, 0), 1.5) / np.maximum(cv2.GaussianBlur(validm, (0, 0), 1.5), 1e-9); dms[dm <= 0] = 0
for s in sel:
    x, y = xs[s], ys[s]
    if x < 40 or y < 40 or x > 984 or y > 984: continue
    d = da[y, x]; dmm = dm[y, x]
    if not (d > 0 and dmm > 0 and dms[y, x] > 0): continue
    X = unproj(true[a], (x, y), d)[0]
    pb = project(true[b], X[None])[0]
    zb = (true[b]['R'] @ X + true[b]['t'])[2]
    ix, iy = int(round(pb[0])), int(round(pb[1]))
    if not (40 < ix < 984 and 40 < iy < 984): continue
    if abs(db[iy, ix] - zb) > 0.01: continue
    shift = rng.normal(0, SIG, 2)   # what a calibration error does locally
    T = GA[y-h:y+h+1, x-h:x+h+1].ravel()
    for dep, tag in [(da, 'gt'), (dm, 'm'), (dm, 'mq'), (dms, 'ms')]:
        # affine J from depth samples 6 px away (production)
        J = np.zeros((2, 2)); dc = dep[y, x]
        for k, off in enumerate([(6, 0), (0, 6)]):
            p1 = (x + off[0], y + off[1]); p0 = (x - off[0], y - off[1])
            d1 = dep[p1[1], p1[0]]; d0 = dep[p0[1], p0[0]]
            if not d1 > 0 or abs(d1 - dc) > 0.02: d1 = dc
            if not d0 > 0 or abs(d0 - dc) > 0.02: d0 = dc
            J[:, k] = (project(true[b], unproj(true[a], p1, d1))[0] - project(true[b], unproj(true[a], p0, d0))[0]) / 12
        pc = project(true[b], unproj(true[a], (x, y), dc))[0] + shift
        margin = h + 8
        bx, by = int(round(pc[0])) - margin, int(round(pc[1])) - margin
        region = GB[by:by+2*margin+1, bx:bx+2*margin+1].astype(np.float32)
        sh = pc - np.array([bx, by]) - J @ np.array([h, h])
        W = np.array([[J[0,0], J[0,1], sh[0]], [J[1,0], J[1,1], sh[1]]], np.float32)
        try:
            rho, W = cv2.findTransformECC(GA[y-h:y+h+1, x-h:x+h+1].astype(np.float32), region, W, cv2.MOTION_AFFINE, crit, None, 1)
            if rho >= 0.9: res['affine_' + tag + 'J'].append(np.linalg.norm(W @ np.array([h, h, 1.0]) + np.array([bx, by]) - pb))
        except cv2.error: pass
        # per-pixel warp from depth (holes / jumps: the centre's depth plane via J)
        dd = dep[y + vv, x + uu].astype(np.float64)
        bad = ~(dd > 0) | (np.abs(dd - dc) > 0.02)
        if tag == 'mq' and (~bad).sum() > 20:
            A = np.c_[np.ones(len(uu)), uu, vv, uu*uu, uu*vv, vv*vv]
            coef = np.linalg.lstsq(A[~bad], dd[~bad], rcond=None)[0]
            dd = A @ coef; bad = np.zeros(len(uu), bool)
        P = project(true[b], unproj(true[a], np.c_[x + uu, y + vv], np.where(bad, dc, dd)))
        lin = pc - shift + (np.c_[uu, vv] @ J.T)
        P[bad] = lin[bad]
        t0 = None
        if PYR:
            # level 1: patch of A1 around (x/2, y/2), predictions at level 0 pixels x+2u
            xa, ya = (x + 0.5) / 2 - 0.5, (y + 0.5) / 2 - 0.5
            T1 = bil(GA1, xa + uu, ya + vv)
            xs0, ys0 = (xa + uu + 0.5) * 2 - 0.5, (ya + vv + 0.5) * 2 - 0.5
            dd1 = bil(dep.astype(np.float64), xs0, ys0)
            bad1 = ~(dd1 > 0) | (np.abs(dd1 - dc) > 0.02)
            P1 = project(true[b], unproj(true[a], np.c_[xs0, ys0], np.where(bad1, dc, dd1)))
            lin1 = pc - shift + (np.c_[xs0 - x, ys0 - y] @ J.T)
            P1[bad1] = lin1[bad1]
            P1 = (P1 + shift + 0.5) / 2 - 0.5
            t1, rho1 = align_trans(T1, P1[:, 0], P1[:, 1], G=(GB1, gxB1, gyB1))
            if t1 is None or rho1 < 0.8: continue
            t0 = 2 * t1
        t, rho = align_trans(T, P[:, 0] + shift[0], P[:, 1] + shift[1], t0=t0)
        if t is not None and rho >= 0.9:
            centre = P[(2*h+1)*h + h] + shift + t
            res['pix_' + tag].append(np.linalg.norm(centre - pb))
            res['bias_' + tag].append(np.dot(centre - pb, shift) / max(np.linalg.norm(shift), 1e-12))
            res['far_' + tag].append(float(np.linalg.norm(centre - pb) > 0.5))
for k, e in res.items():
    e = np.array(e); print(f'{k}: kept {len(e)} err pct50/75/90 {np.round(np.percentile(e, [50, 75, 90]), 3)} mean {e.mean():.3f}')

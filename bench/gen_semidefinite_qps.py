# Seeded generator of semidefinite QPs with many free variables in the QPS format coman-qp reads
# (python3, standard library only): python3 bench/gen_semidefinite_qps.py OUT_DIR writes GENHS28
# generalised to n = 10…300, rank-deficient sparse least squares, partly quadratic LPs and
# small-curvature problems (docs/performance.md, "Semidefinite QPs with many free variables").
import random, sys, os
out = sys.argv[1]
os.makedirs(out, exist_ok=True)

def write(name, n, H, g, eqs, ineqs, bounds, const=0.0):
    # H: dict (i,j) i>=j -> value; g: list; eqs: list of (row dict, rhs); ineqs: list of (row dict, lo, hi)
    # bounds: list of (lo, hi) with None = infinite
    with open(os.path.join(out, name + ".qps"), "w") as f:
        f.write(f"NAME          {name.upper()}\nROWS\n N  OBJ\n")
        for k in range(len(eqs)): f.write(f" E  E{k}\n")
        for k, (r, lo, hi) in enumerate(ineqs):
            f.write(f" {'G' if lo is not None else 'L'}  C{k}\n")
        f.write("COLUMNS\n")
        cols = [[] for _ in range(n)]
        for j in range(n):
            cols[j].append(("OBJ", g[j]))
        for k, (r, b) in enumerate(eqs):
            for j, v in r.items(): cols[j].append((f"E{k}", v))
        for k, (r, lo, hi) in enumerate(ineqs):
            for j, v in r.items(): cols[j].append((f"C{k}", v))
        for j in range(n):
            for rn, v in cols[j]: f.write(f"    X{j}  {rn}  {v!r}\n")
        f.write("RHS\n")
        if const != 0: f.write(f"    RHS  OBJ  {-const!r}\n")
        for k, (r, b) in enumerate(eqs):
            if b != 0: f.write(f"    RHS  E{k}  {b!r}\n")
        for k, (r, lo, hi) in enumerate(ineqs):
            v = lo if lo is not None else hi
            if v != 0: f.write(f"    RHS  C{k}  {v!r}\n")
        rng = [(k, lo, hi) for k, (r, lo, hi) in enumerate(ineqs) if lo is not None and hi is not None]
        if rng:
            f.write("RANGES\n")
            for k, lo, hi in rng: f.write(f"    RNG  C{k}  {hi - lo!r}\n")
        f.write("BOUNDS\n")
        for j, (lo, hi) in enumerate(bounds):
            if lo is None and hi is None: f.write(f" FR BND  X{j}\n")
            else:
                if lo is None: f.write(f" MI BND  X{j}\n")
                elif lo != 0: f.write(f" LO BND  X{j}  {lo!r}\n")
                if hi is not None: f.write(f" UP BND  X{j}  {hi!r}\n")
        f.write("QUADOBJ\n")
        for (i, j), v in sorted(H.items(), key=lambda t: (t[0][1], t[0][0])):
            if v != 0: f.write(f"    X{j}  X{i}  {v!r}\n")
        f.write("ENDATA\n")

def gram(D, n):
    H = {}
    for row in D:
        items = list(row.items())
        for a, va in items:
            for b, vb in items:
                if a >= b: H[(a, b)] = H.get((a, b), 0.0) + va * vb
    return H

# 1. GENHS28 generalised: min sum (x_i + x_{i+1})^2, x_i + 2x_{i+1} + 3x_{i+2} = 1, all free.
for n in (10, 50, 100, 200, 300):
    D = [{i: 1.0, i + 1: 1.0} for i in range(n - 1)]
    H = {k: 2 * v for k, v in gram(D, n).items()}
    eqs = [({i: 1.0, i + 1: 2.0, i + 2: 3.0}, 1.0) for i in range(n - 2)]
    write(f"genhs28_{n}", n, H, [0.0] * n, eqs, [], [(None, None)] * n)

# 2. Rank-deficient least squares, free variables, equalities and two-sided rows, g in range(H).
for n in (40, 100, 200, 300):
    rnd = random.Random(1000 + n)
    r = n // 2
    D = []
    for _ in range(r):
        row = {}
        for j in rnd.sample(range(n), 4): row[j] = rnd.uniform(-1, 1)
        D.append(row)
    H = gram(D, n)
    c = [rnd.uniform(-1, 1) for _ in range(r)]
    g = [0.0] * n
    for k, row in enumerate(D):
        for j, v in row.items(): g[j] += c[k] * v
    x0 = [rnd.uniform(-1, 1) for _ in range(n)]
    def mk():
        return {j: rnd.uniform(-1, 1) for j in rnd.sample(range(n), 5)}
    eqs = []
    for _ in range(n // 8):
        row = mk(); eqs.append((row, sum(v * x0[j] for j, v in row.items())))
    ineqs = []
    for _ in range(n // 2):
        row = mk(); v = sum(vv * x0[j] for j, vv in row.items())
        ineqs.append((row, v - rnd.uniform(0, 0.3), v + rnd.uniform(0, 0.3)))
    bounds = [(None, None) if j % 3 else (x0[j] - 1.0, x0[j] + 1.0) for j in range(n)]
    write(f"lsq_free_{n}", n, H, g, eqs, ineqs, bounds)

# 3. Partly quadratic LP (like the Q versions of netlib LPs): diagonal H on half the variables
#    (free), the other half linear with boxes; equality and inequality rows.
for n in (40, 100, 200, 300):
    rnd = random.Random(2000 + n)
    H = {(j, j): rnd.uniform(0.1, 2.0) for j in range(0, n, 2)}
    g = [rnd.uniform(-1, 1) for _ in range(n)]
    x0 = [rnd.uniform(0, 1) for _ in range(n)]
    def mk():
        return {j: rnd.uniform(-1, 1) for j in rnd.sample(range(n), 6)}
    eqs = []
    for _ in range(n // 6):
        row = mk(); eqs.append((row, sum(v * x0[j] for j, v in row.items())))
    ineqs = []
    for _ in range(n // 2):
        row = mk(); v = sum(vv * x0[j] for j, vv in row.items())
        ineqs.append((row, None, v + rnd.uniform(0, 0.5)))
    bounds = [(None, None) if j % 2 == 0 else (0.0, 2.0) for j in range(n)]
    write(f"qlp_{n}", n, H, g, eqs, ineqs, bounds)

# 4. Small curvature: least squares of full rank but with singular values down to 1e-4 (curvature
#    1e-8 relative), free variables, a few rows.
for n in (50, 150):
    rnd = random.Random(3000 + n)
    D = []
    for i in range(n):
        s = 10 ** (-4 * i / (n - 1)) if i % 2 else 1.0
        row = {i: s}
        j = (i + 1) % n
        row[j] = row.get(j, 0.0) + 0.3 * s
        D.append(row)
    H = gram(D, n)
    g = [rnd.uniform(-1, 1) * 1e-3 for _ in range(n)]
    ineqs = []
    for _ in range(n // 3):
        row = {j: rnd.uniform(-1, 1) for j in rnd.sample(range(n), 5)}
        ineqs.append((row, -1.0, 1.0))
    write(f"smallcurv_{n}", n, H, g, [], ineqs, [(None, None)] * n)

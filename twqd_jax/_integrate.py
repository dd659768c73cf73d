"""The integrator: one generic RK4 step and one time-loop driver (docs/model.md §7).

Three layers, each knowing only what it must:

* :func:`rk4` — one classical Runge–Kutta step of ``y' = f(t, y)`` over any pytree.
  It knows nothing about vehicles.
* :func:`twqd_jax._simulate.model_step` — the vehicle's step: RK4 over the vector field
  :func:`~twqd_jax.derivatives` with the stop latch applied as a step-level event (it
  scales the step's rates and is advanced after the step).
* :func:`run_steps` — the one time loop. What each caller needs is an argument: a stored
  series (``record``), running reductions (``reduce``), early exit at the stop or at a
  caller's event (``stop_when``), a batch sharing one trip count (``axis_name``), and
  reverse-mode support (``reverse=True``). ``simulate``, ``sweep`` and the
  reconstruction all call it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

RK4_NODES = (0.0, 0.5, 0.5, 1.0)  # classical RK4: stage times as fractions of dt
RK4_WEIGHTS = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
BLOCK = 50  # steps per block of the reverse-mode loop; blocks after the stop are skipped


def steps_bucket(n_steps: int) -> int:
    """The static loop length for a horizon of ``n_steps`` steps: the smallest power of
    two number of :data:`BLOCK`-step blocks that holds it (50, 100, 200, 400, 800, … steps);
    above 4 096 blocks (204 800 steps), the next multiple of an eighth of the power of two
    below it.

    A loop compiled for it runs any horizon up to it exactly (``run_steps(..., limit=)``),
    so horizons from just over half of it up to it share one compiled program: at 5 ms,
    2.05–4 s, 4.05–8 s, 8.05–16 s. The price is a series buffer at most twice as long
    (its rows past the horizon are the held state's; at most 1/8 longer for the longest
    horizons, whose buffers are large), against a recompile of the whole loop per horizon
    (measured 5–11 s each for ``simulate``'s, docs/model.md §7.6)."""
    n = int(n_steps)
    if n < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    need = -(-n // BLOCK)
    blocks = 1
    while blocks < need:
        blocks *= 2
    if blocks > 4096:
        eighth = blocks // 16  # an eighth of the power of two below
        blocks = -(-need // eighth) * eighth
    return blocks * BLOCK


def _axpy(a, x, y):
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def rk4(f, y, t, dt, *, stage_loop: bool = False):
    """One classical RK4 step of ``y' = f(t, y)``: returns ``(y_new, aux)``.

    Args:
        f: vector field ``f(t, y) -> (dy/dt, aux)``, ``dy/dt`` a pytree like ``y``;
            ``aux`` is returned for the first stage (the state at ``t``).
        y: state pytree.  t: time [s].  dt: step [s].
        stage_loop: run the four stages in an inner ``lax.scan`` (one copy of ``f`` in the
            compiled program instead of four): the same result to rounding, 2–3× faster to
            compile under ``jax.jacfwd`` but slower to run (benchmarks/RESULTS.md).
    """
    if stage_loop:
        nodes = jnp.asarray(RK4_NODES, jnp.result_type(dt))
        weights = jnp.asarray(RK4_WEIGHTS, jnp.result_type(dt))
        # k0 = 0·y, not zeros_like: the stage carry then has y's tangents and batch axes
        # from the start, and jvp/vmap need no fixpoint passes over f
        k0 = jax.tree_util.tree_map(lambda x: 0.0 * x, y)

        def stage(carry, cw):
            k_prev, acc = carry
            c, w = cw
            k, aux = f(t + c * dt, _axpy(c * dt, k_prev, y))
            return (k, _axpy(w * dt, k, acc)), aux

        (_, new), auxs = jax.lax.scan(stage, (k0, y), (nodes, weights))
        return new, jax.tree_util.tree_map(lambda a: a[0], auxs)
    k1, aux = f(t, y)
    k2, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k1, y))
    k3, _ = f(t + 0.5 * dt, _axpy(0.5 * dt, k2, y))
    k4, _ = f(t + dt, _axpy(dt, k3, y))
    new = jax.tree_util.tree_map(
        lambda s, a, b, c, d: s + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), y, k1, k2, k3, k4
    )
    return new, aux


def _going(moving, stop_when, state, axis_name):
    """Whether the loop goes on: ``moving(state)`` and not ``stop_when(state)``, shared
    by an enclosing vmap axis when ``axis_name`` is given (true while any member goes)."""
    go = moving(state)
    if stop_when is not None:
        go = go & ~stop_when(state)
    go = go.astype(jnp.int32)
    if axis_name is not None:
        go = jax.lax.pmax(go, axis_name)
    return go > 0


def run_steps(step, y0, n_steps: int, dt, *, moving, record=None, tail=None, reduce=None,
              acc0=None, stop_when=None, axis_name=None, reverse: bool = False,
              checkpoint: str = "none", anchor=0.0, small_body: bool = False,
              limit=None):  # fmt: skip
    """Integrate ``y0`` with ``step`` for at most ``n_steps`` fixed steps of ``dt``.

    Args:
        step: ``step(y, t, dt) -> (y_new, aux)`` (e.g. the vehicle's model step).
        y0: initial state pytree.  n_steps: static number of steps.  dt: step [s] (array).
        moving: ``moving(y) -> bool``: false once the system is frozen (the vehicle's stop
            latch is closed); later steps would change nothing, so the loop may end.
        record: ``record(y_k, aux_k) -> row`` stored for k = 0 … n_steps − 1 (the state
            before each step, with the step's first-stage ``aux``); rows are returned
            with shape (n_steps + 1, …), the last one ``tail(y_final)``. ``None``: no
            series.
        tail: ``tail(y_final) -> row`` for the rows after the loop has ended (frozen
            system); default ``record(y_final, None)``.
        reduce: ``reduce(acc, y_new) -> acc`` after every step (running maxima);
            ``acc0`` its initial value.
        stop_when: optional ``stop_when(y) -> bool``: end the loop there too (an event
            such as reaching a point of impact); the state is the first one past it.
        axis_name: name of an enclosing ``vmap`` axis: the batch shares one trip count
            (the loop goes on while any member moves), so the carry is not selected per
            member and the series buffers are written in place.
        reverse: ``True``: a fixed-length ``lax.scan`` over blocks of :data:`BLOCK` steps,
            each a ``lax.cond`` that skips the blocks once frozen — every transformation
            passes (``grad``, ``jvp``, ``vmap``). ``False``: a ``lax.while_loop`` that ends
            at the stop (forward mode and ``vmap`` only; no reverse mode).
        checkpoint: reverse mode's memory for gradients: ``"none"`` (every stage kept),
            ``"step"`` (``jax.checkpoint`` on each step: the states only) or ``"nested"``
            (also on each block of :data:`BLOCK` steps: one state per block, each block
            recomputed once more in the backward pass).
        anchor: a zero that depends on every input the step depends on
            (:func:`twqd_jax.carry_anchor`), added to the initial carry so that
            ``jvp``/``vmap`` of nested loops need no fixpoint re-traces.
        small_body: with ``record``, run each step inside an always-taken
            ``lax.cond`` so that XLA:CPU keeps the loop body on the calling thread
            (docs/model.md §7.6): 1.1–1.4× faster for the values of one scenario and
            1.2× for a forward-mode Jacobian, but 5–20% slower when the loop is
            differentiated in reverse mode, so reverse-mode callers go without.
        limit: optional traced number of steps ≤ ``n_steps`` (an int scalar): the loop
            stops there as if ``n_steps`` were ``limit``, and the rows from ``limit`` on
            are ``tail`` rows of the state held there. ``n_steps`` then only sizes the
            compiled loop and its series, so that nearby horizons share one program
            (:func:`steps_bucket`).

    Returns:
        ``(y_final, acc, rows, k_end)``: the final state, the reduction (``None`` without
        ``reduce``), the rows (``None`` without ``record``) and the number of steps
        integrated (``n_steps``, or ``limit``, in reverse mode, where frozen blocks are
        skipped instead).
    """
    add = lambda tree: jax.tree_util.tree_map(lambda x: x + anchor, tree)  # noqa: E731
    y0 = add(y0)
    acc0 = add(acc0) if reduce is not None else None
    if tail is None and record is not None:
        tail = lambda y: record(y, None)  # noqa: E731
    if checkpoint not in ("none", "step", "nested"):
        raise ValueError(f"checkpoint must be 'none', 'step' or 'nested', got {checkpoint!r}")
    if limit is not None:
        limit = jnp.minimum(jnp.asarray(limit, jnp.int32), n_steps)
    if reverse:
        return _scan_loop(step, y0, n_steps, dt, moving, record, tail, reduce, acc0,
                          stop_when, axis_name, checkpoint, small_body, limit)  # fmt: skip
    return _while_loop(step, y0, n_steps, dt, moving, record, tail, reduce, acc0, stop_when,
                       axis_name, anchor, small_body, limit)  # fmt: skip


def _one(step, y, k, dt, reduce, acc):
    new, aux = step(y, k.astype(dt.dtype) * dt, dt)
    if reduce is not None:
        acc = reduce(acc, new)
    return new, aux, acc


def _in_cond(always, stepped, tail, y, acc):
    """``stepped(y, acc)`` inside a ``lax.cond`` on ``always`` (true at run time: the
    loop's own bound). XLA:CPU runs a sequence of kernels on the calling thread when all
    its buffers are at most 512 bytes or it holds at most 8 kernels; a body that writes a
    row into the series buffer fails the first, and the conditional makes the body pass
    the second and the step's own kernels the first (docs/model.md §7.6)."""
    return jax.lax.cond(always, stepped, lambda y, acc: (y, acc, tail(y)), y, acc)


def _while_loop(step, y0, n_steps, dt, moving, record, tail, reduce, acc0, stop_when,
                axis_name, anchor, small_body, limit):  # fmt: skip
    end = n_steps if limit is None else limit
    rows0 = None
    if record is not None:
        _, aux_shape = jax.eval_shape(lambda y: step(y, 0.0 * dt, dt), y0)
        row_shape = jax.eval_shape(record, y0, aux_shape)
        rows0 = jax.tree_util.tree_map(
            lambda s: jnp.zeros((n_steps + 1,) + s.shape, s.dtype) + anchor, row_shape
        )

    def cond(carry):
        k, y = carry[0], carry[1]
        return (k < end) & _going(moving, stop_when, y, axis_name)

    def body(carry):
        k, y, acc, rows = carry
        if record is None:
            new, _, acc = _one(step, y, k, dt, reduce, acc)
            return k + 1, new, acc, rows

        def stepped(y, acc):
            new, aux, acc = _one(step, y, k, dt, reduce, acc)
            return new, acc, record(y, aux)

        if small_body:  # the step inside a conditional that is always taken: see _in_cond
            new, acc, row = _in_cond(k < n_steps, stepped, tail, y, acc)
        else:
            new, acc, row = stepped(y, acc)
        rows = jax.tree_util.tree_map(
            lambda buf, r: jax.lax.dynamic_update_index_in_dim(buf, r, k, 0), rows, row
        )
        return k + 1, new, acc, rows

    k_end, final, acc, rows = jax.lax.while_loop(
        cond, body, (jnp.asarray(0, jnp.int32), y0, acc0, rows0)
    )
    if record is not None:
        done = jnp.arange(n_steps + 1) >= k_end
        rows = jax.tree_util.tree_map(
            lambda buf, r: jnp.where(done.reshape((-1,) + (1,) * r.ndim), r, buf),
            rows, tail(final),
        )  # fmt: skip
    return final, acc, rows, k_end


def _scan_loop(step, y0, n_steps, dt, moving, record, tail, reduce, acc0, stop_when,
               axis_name, checkpoint, small_body, limit):  # fmt: skip
    n_blocks = -(-n_steps // BLOCK)
    ragged = n_blocks * BLOCK != n_steps
    end = n_steps if limit is None else limit

    def sel(keep, a, b):
        return jax.tree_util.tree_map(lambda x, y: jnp.where(keep, x, y), a, b)

    def one(carry, k):
        y, acc = carry

        def stepped(y, acc):
            new, aux, acc_new = _one(step, y, k, dt, reduce, acc)
            row = record(y, aux) if record is not None else None
            if ragged or limit is not None:  # the last block runs past the end: hold there
                keep = k < end
                new = sel(keep, new, y)
                if reduce is not None:
                    acc_new = sel(keep, acc_new, acc)
                if limit is not None and record is not None:  # rows from the end on: tail
                    row = sel(keep, row, tail(y))
            return new, acc_new, row

        if record is not None and small_body:
            new, acc_new, row = _in_cond(k >= 0, stepped, tail, y, acc)
        else:
            new, acc_new, row = stepped(y, acc)
        return (new, acc_new), row

    if checkpoint != "none":
        one = jax.checkpoint(one)

    def block(carry, b):
        ks = b * BLOCK + jnp.arange(BLOCK, dtype=jnp.int32)

        def run(c):
            return jax.lax.scan(one, c, ks)

        def frozen(c):
            if record is None:
                return c, None
            row = tail(c[0])
            return c, jax.tree_util.tree_map(
                lambda r: jnp.broadcast_to(r, (BLOCK,) + r.shape), row
            )

        go = _going(moving, stop_when, carry[0], axis_name)
        if limit is not None:
            go = go & (b * BLOCK < limit)
        return jax.lax.cond(go, run, frozen, carry)

    if checkpoint == "nested":
        block = jax.checkpoint(block)

    (final, acc), rows = jax.lax.scan(block, (y0, acc0), jnp.arange(n_blocks, dtype=jnp.int32))
    if record is not None:
        rows = jax.tree_util.tree_map(
            lambda r, last: jnp.concatenate([r.reshape((-1,) + r.shape[2:])[:n_steps], last[None]]),
            rows, tail(final),
        )  # fmt: skip
    return final, acc, rows, jnp.asarray(end, jnp.int32)

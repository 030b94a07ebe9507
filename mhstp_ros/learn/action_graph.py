"""Action graph: salient poses shared by all actions, one transition graph per action.

The online classifier of the thesis (Section 4.3.2-4.3.4, after Li, Zhang & Liu 2008):

* **salient poses** are the components of a k-means-initialised Gaussian mixture fitted to
  the reduced non-neutral short MH-STPs of all training actions (no labels used);
* every action ``psi`` has a prior ``p(psi)``, a start distribution ``pi_psi`` over the poses
  and a pose transition matrix ``A_psi``, counted from the hard pose assignments of its
  training sequences;
* an observed run ``x_1..x_n`` is scored per action as
  ``log p(psi) + log pi_psi[s_1] + sum log A_psi[s_t-1, s_t] + sum log p(x_t | s_t)``
  along a pose path ``s`` found by one of three decoders (:data:`DECODERS`).

Everything is in log space; ``-inf`` marks an impossible path. With hard counts (mode 1) a
path that uses a transition no action was trained on scores ``-inf`` for every action, which
the caller reports as *unknown*. Mode 2 (``transitions='em'``) replaces zeros by a small
probability, renormalises and re-estimates each action's start/transition probabilities by
Baum-Welch EM with the salient poses kept fixed (thesis 4.4), so no transition stays zero.

Sequences follow the hmmlearn convention: one concatenated ``X`` of shape
``(n_observations, n_features)`` plus ``lengths`` (observations per sequence).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp
from sklearn.base import BaseEstimator
from sklearn.mixture import GaussianMixture
from sklearn.utils.validation import check_array, check_is_fitted

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.fitted_state import FittedArrays, check_shapes, dims

#: Decoder names accepted by :meth:`ActionGraph.decode` / :meth:`ActionGraph.score`.
DECODERS: tuple[str, ...] = ('global-viterbi', 'action-viterbi', 'max-likelihood')
TRANSITION_MODES: tuple[str, ...] = ('counts', 'em')
COVARIANCE_TYPES: tuple[str, ...] = ('diag', 'full', 'spherical')
#: Two action scores closer than this (in log units) are a tie (thesis 4.3.4: unknown).
TIE_TOLERANCE = 1e-9


def split_lengths(n: int, lengths: Sequence[int] | np.ndarray | None) -> list[slice]:
    """Slices of the concatenated observations, validating ``lengths`` against ``n``."""
    if lengths is None:
        return [slice(0, n)]
    lengths = np.asarray(lengths, dtype=np.int64)
    if lengths.ndim != 1 or np.any(lengths < 1):
        raise ValueError('lengths must be a 1-D array of positive integers')
    if int(lengths.sum()) != n:
        raise ValueError(f'lengths sum to {int(lengths.sum())} but X has {n} observations')
    ends = np.cumsum(lengths)
    return [slice(int(e - m), int(e)) for e, m in zip(ends, lengths, strict=True)]


def _log(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide='ignore'):
        return np.log(p)


def viterbi(log_start: np.ndarray, log_trans: np.ndarray,
            log_emission: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Most likely state paths of one observation sequence under several chains at once.

    Args:
        log_start: (M, K) log start probabilities of M chains (or (K,) for one chain).
        log_trans: (M, K, K) log transition matrices, ``[m, i, j] = log p(j | i)``.
        log_emission: (T, K) log ``p(x_t | state)``.

    Returns:
        ``(log_prob, paths)``: (M,) best path log probabilities (``-inf`` if every path is
        impossible) and (M, T) state paths (for one chain: a scalar and a (T,) path).
    """
    single = np.ndim(log_start) == 1
    ls = np.atleast_2d(log_start)
    lt = log_trans[None] if single else log_trans
    n_t = log_emission.shape[0]
    m, k = ls.shape
    back = np.zeros((n_t, m, k), dtype=np.intp)
    delta = ls + log_emission[0][None, :]
    for t in range(1, n_t):
        cand = delta[:, :, None] + lt                     # (M, K_from, K_to)
        back[t] = np.argmax(cand, axis=1)
        delta = np.take_along_axis(cand, back[t][:, None, :], axis=1)[:, 0, :]
        delta = delta + log_emission[t][None, :]
    paths = np.empty((m, n_t), dtype=np.intp)
    paths[:, -1] = np.argmax(delta, axis=1)
    best = delta[np.arange(m), paths[:, -1]]
    for t in range(n_t - 1, 0, -1):
        paths[:, t - 1] = back[t, np.arange(m), paths[:, t]]
    if single:
        return best[0], paths[0]
    return best, paths


def path_log_prob(log_start: np.ndarray, log_trans: np.ndarray, log_emission: np.ndarray,
                  path: np.ndarray) -> np.ndarray:
    """Log probability of one fixed state path under M chains: (M,) (``-inf`` if impossible)."""
    ls = np.atleast_2d(log_start)
    lt = log_trans[None] if np.ndim(log_start) == 1 else log_trans
    em = log_emission[np.arange(len(path)), path].sum()
    lp = ls[:, path[0]] + em
    if len(path) > 1:
        lp = lp + lt[:, path[:-1], path[1:]].sum(axis=1)
    return lp if np.ndim(log_start) > 1 else lp[0]


def forward_backward(log_start: np.ndarray, log_trans: np.ndarray,
                     log_emission: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Posterior state and transition statistics of one sequence under one chain.

    Returns:
        ``(log_prob, gamma, xi_sum)``: the sequence log likelihood, (T, K) state posteriors
        and the (K, K) expected transition counts summed over time.
    """
    n_t, k = log_emission.shape
    log_alpha = np.empty((n_t, k))
    log_beta = np.zeros((n_t, k))
    log_alpha[0] = log_start + log_emission[0]
    for t in range(1, n_t):
        log_alpha[t] = logsumexp(log_alpha[t - 1][:, None] + log_trans, axis=0) + log_emission[t]
    for t in range(n_t - 2, -1, -1):
        log_beta[t] = logsumexp(log_trans + (log_emission[t + 1] + log_beta[t + 1])[None, :],
                                axis=1)
    log_prob = float(logsumexp(log_alpha[-1]))
    if not np.isfinite(log_prob):
        return log_prob, np.zeros((n_t, k)), np.zeros((k, k))
    gamma = np.exp(log_alpha + log_beta - log_prob)
    if n_t > 1:
        log_xi = (log_alpha[:-1, :, None] + log_trans[None]
                  + (log_emission[1:] + log_beta[1:])[:, None, :] - log_prob)
        xi_sum = np.exp(logsumexp(log_xi, axis=0))
    else:
        xi_sum = np.zeros((k, k))
    return log_prob, gamma, xi_sum


@dataclass
class GraphResult:
    """Stage-1 outcome for one observed run.

    ``label`` is ``None`` when the graph cannot decide (every action ``-inf`` or a tie).
    ``margin`` is best minus second-best action log score (``inf`` if only one is finite,
    ``nan`` if none is). ``scores`` are the (n_actions,) joint log scores.
    """

    label: str | None
    scores: np.ndarray
    margin: float
    path: np.ndarray


class ActionGraph(FittedArrays, BaseEstimator):
    """Salient-pose action graph classifier over reduced short MH-STP sequences.

    Args:
        n_poses: number of salient poses (GMM components); thesis optimum 45.
        covariance_type: GMM covariance, one of :data:`COVARIANCE_TYPES`.
        transitions: ``'counts'`` (mode 1: relative frequencies as counted) or ``'em'``
            (mode 2: zeros smoothed to ``smoothing``, renormalised, then ``n_iter`` rounds of
            per-action Baum-Welch on start/transition probabilities, poses fixed).
        decoder: default decoder, one of :data:`DECODERS`.
        smoothing: probability that replaces zeros before the mode-2 EM.
        n_iter: maximum EM iterations per action (mode 2).
        tol: EM stops when the log likelihood improves by less than this.
        reg_covar: added to GMM covariance diagonals (numerical floor).
        random_state: seed for the k-means/GMM initialisation.

    Fitted state (``K`` poses of ``d`` dimensions, ``C`` actions): ``means_`` (K, d),
    ``covariances_`` ((K, d, d), (K, d) or (K,) by ``covariance_type``), ``weights_`` (K,),
    ``classes_`` (C,), ``class_log_prior_`` (C,), ``startprob_`` (C, K), ``transmat_``
    (C, K, K) and the pooled ``global_startprob_`` (K,) / ``global_transmat_`` (K, K) the
    global decoder searches with.
    """

    FITTED = ('means_', 'covariances_', 'weights_', 'classes_', 'class_log_prior_',
              'startprob_', 'transmat_', 'global_startprob_', 'global_transmat_')
    FITTED_DTYPES = {'classes_': np.str_}

    def __init__(self, n_poses: int = 45, *, covariance_type: str = 'diag',
                 transitions: str = 'counts', decoder: str = 'global-viterbi',
                 smoothing: float = 1e-3, n_iter: int = 10, tol: float = 1e-2,
                 reg_covar: float = 1e-4, random_state: int | None = None):
        self.n_poses = n_poses
        self.covariance_type = covariance_type
        self.transitions = transitions
        self.decoder = decoder
        self.smoothing = smoothing
        self.n_iter = n_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, lengths: Sequence[int] | np.ndarray,
            y: Sequence[str] | np.ndarray) -> ActionGraph:
        """Fit salient poses on all observations, then per-action graphs.

        Args:
            X: (n_observations, n_features) reduced non-neutral short MH-STPs, concatenated.
            lengths: (n_sequences,) observations per sequence.
            y: (n_sequences,) action label of every sequence.
        """
        if self.transitions not in TRANSITION_MODES:
            raise ValueError(f'transitions must be one of {TRANSITION_MODES}, '
                             f'got {self.transitions!r}')
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(f'covariance_type must be one of {COVARIANCE_TYPES}, '
                             f'got {self.covariance_type!r}')
        self._check_decoder(self.decoder)
        if not (0.0 < self.smoothing < 1.0):
            raise ValueError(f'smoothing must be in (0, 1), got {self.smoothing}')
        X = check_array(X, dtype=np.float64)
        slices = split_lengths(X.shape[0], lengths)
        y = np.asarray(y)
        if y.shape != (len(slices),):
            raise ValueError(f'y must have one label per sequence ({len(slices)}), '
                             f'got shape {y.shape}')
        n_poses = int(self.n_poses)
        if n_poses < 1 or n_poses > X.shape[0]:
            raise ValueError(f'n_poses must be in [1, n_observations={X.shape[0]}], '
                             f'got {self.n_poses}')
        gmm = GaussianMixture(n_poses, covariance_type=self.covariance_type,
                              init_params='kmeans', reg_covar=self.reg_covar,
                              random_state=self.random_state, max_iter=200)
        gmm.fit(X)
        self.means_ = gmm.means_
        self.covariances_ = gmm.covariances_
        self.weights_ = gmm.weights_
        self._prepare_emission()
        self.n_features_in_ = X.shape[1]
        self.classes_ = np.unique(y)
        n_cls = len(self.classes_)
        log_b = self.log_emission(X)
        states = np.argmax(log_b + _log(self.weights_)[None, :], axis=1)
        start = np.zeros((n_cls, n_poses))
        trans = np.zeros((n_cls, n_poses, n_poses))
        cls_index = np.searchsorted(self.classes_, y)
        for sl, c in zip(slices, cls_index, strict=True):
            s = states[sl]
            start[c, s[0]] += 1
            np.add.at(trans[c], (s[:-1], s[1:]), 1)
        counts = np.bincount(cls_index, minlength=n_cls).astype(np.float64)
        self.class_log_prior_ = np.log(counts / counts.sum())
        g_start = start.sum(axis=0)
        g_trans = trans.sum(axis=0)
        self.global_startprob_ = g_start / g_start.sum()
        self.global_transmat_ = _normalise_rows(g_trans)
        self.startprob_ = start / start.sum(axis=1, keepdims=True)
        self.transmat_ = _normalise_rows(trans)
        self.em_log_likelihood_ = np.full(n_cls, np.nan)
        if self.transitions == 'em':
            self._fit_em(log_b, slices, cls_index)
        self._cache_logs()
        return self

    def _fit_em(self, log_b: np.ndarray, slices: list[slice], cls_index: np.ndarray) -> None:
        eps = float(self.smoothing)
        k = self.n_poses
        floor = 1e-12
        for c in range(len(self.classes_)):
            start = _smooth(self.startprob_[c], eps)
            trans = _smooth(self.transmat_[c], eps)
            seqs = [log_b[sl] for sl, ci in zip(slices, cls_index, strict=True) if ci == c]
            prev = -np.inf
            for _ in range(int(self.n_iter)):
                ls, lt = np.log(start), np.log(trans)
                total, s_acc, t_acc = 0.0, np.zeros(k), np.zeros((k, k))
                for lb in seqs:
                    lp, gamma, xi = forward_backward(ls, lt, lb)
                    total += lp
                    s_acc += gamma[0]
                    t_acc += xi
                start = (s_acc + floor) / (s_acc + floor).sum()
                visited = t_acc.sum(axis=1) > 0
                new_trans = trans.copy()
                new_trans[visited] = t_acc[visited] + floor
                trans = new_trans / new_trans.sum(axis=1, keepdims=True)
                if total - prev < self.tol:
                    prev = total
                    break
                prev = total
            self.startprob_[c] = start
            self.transmat_[c] = trans
            self.em_log_likelihood_[c] = prev
        # the global matrices used for path search are smoothed the same way
        self.global_startprob_ = _smooth(self.global_startprob_, eps)
        self.global_transmat_ = _smooth(self.global_transmat_, eps)

    def _prepare_emission(self) -> None:
        d = self.means_.shape[1]
        cov = np.asarray(self.covariances_, dtype=np.float64)
        if self.covariance_type == 'full':
            chol = np.linalg.cholesky(cov)                          # (K, d, d)
            self._prec_chol = np.linalg.inv(chol).transpose(0, 2, 1)  # x @ P gives whitened
            log_det = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        elif self.covariance_type == 'diag':
            self._prec_chol = 1.0 / np.sqrt(cov)                     # (K, d)
            log_det = np.log(cov).sum(axis=1)
        else:
            self._prec_chol = 1.0 / np.sqrt(cov)                     # (K,)
            log_det = d * np.log(cov)
        self._log_norm = -0.5 * (d * np.log(2 * np.pi) + log_det)

    def _cache_logs(self) -> None:
        self._log_start = _log(self.startprob_)
        self._log_trans = _log(self.transmat_)
        self._log_gstart = _log(self.global_startprob_)
        self._log_gtrans = _log(self.global_transmat_)

    # ---------------------------------------------------------------- inference
    def log_emission(self, X: np.ndarray) -> np.ndarray:
        """(n, K) log Gaussian density ``log p(x | pose)`` of every observation and pose."""
        X = np.asarray(X, dtype=np.float64)
        if self.covariance_type == 'full':
            diff = X[:, None, :] - self.means_[None]                 # (n, K, d)
            z = np.einsum('nkd,kde->nke', diff, self._prec_chol)
            maha = (z * z).sum(axis=2)
        elif self.covariance_type == 'diag':
            z = (X[:, None, :] - self.means_[None]) * self._prec_chol[None]
            maha = (z * z).sum(axis=2)
        else:
            sq = ((X[:, None, :] - self.means_[None]) ** 2).sum(axis=2)
            maha = sq * (self._prec_chol ** 2)[None]
        return self._log_norm[None, :] - 0.5 * maha

    def _check_decoder(self, decoder: str) -> str:
        if decoder not in _DECODE:
            raise ValueError(f'unknown decoder {decoder!r}; choose one of {DECODERS}')
        return decoder

    def score_run(self, X: np.ndarray, decoder: str | None = None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
        """Joint log scores of one run for every action and the chosen pose path.

        Returns:
            ``(scores, path)``: (n_actions,) ``log p(psi) + log p(s | psi) + log p(x | s)``
            and the (T,) pose path (for the action-specific decoder: the best action's).
        """
        check_is_fitted(self, 'transmat_')
        name = self._check_decoder(decoder or self.decoder)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_ or X.shape[0] < 1:
            raise ValueError(f'X must have shape (T>=1, {self.n_features_in_}), got {X.shape}')
        return _DECODE[name](self, self.log_emission(X))

    def _decode_global(self, log_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, path = viterbi(self._log_gstart, self._log_gtrans, log_b)
        scores = path_log_prob(self._log_start, self._log_trans, log_b, path)
        return scores + self.class_log_prior_, path

    def _decode_action(self, log_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        best, paths = viterbi(self._log_start, self._log_trans, log_b)
        scores = best + self.class_log_prior_
        return scores, paths[int(np.argmax(scores))]

    def _decode_ml(self, log_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        path = np.argmax(log_b, axis=1)
        scores = path_log_prob(self._log_start, self._log_trans, log_b, path)
        return scores + self.class_log_prior_, path

    def forward_scores(self, X: np.ndarray) -> np.ndarray:
        """(n_actions,) ``log p(psi) + log p(x_1..x_T | psi)`` by the forward algorithm.

        Sums over every pose path of each action's own graph instead of following one
        decoded path, so it is defined on any prefix of a run (the running score of a run
        still going on) and an action is ``-inf`` only when no path of it explains ``X``.
        """
        check_is_fitted(self, 'transmat_')
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_ or X.shape[0] < 1:
            raise ValueError(f'X must have shape (T>=1, {self.n_features_in_}), got {X.shape}')
        log_b = self.log_emission(X)
        top = log_b.max(axis=1)                    # scaled forward pass, in probability space
        b = np.exp(log_b - top[:, None])
        alpha = self.startprob_ * b[0][None, :]                        # (C, K)
        log_l = top.sum() + self.class_log_prior_
        for t in range(len(b)):
            if t:
                alpha = (alpha[:, None, :] @ self.transmat_)[:, 0, :] * b[t][None, :]
            c = alpha.sum(axis=1)
            with np.errstate(divide='ignore'):
                log_l = log_l + np.log(c)
            alpha = alpha / np.where(c > 0, c, 1.0)[:, None]
        return log_l

    def classify_run(self, X: np.ndarray, decoder: str | None = None) -> GraphResult:
        """Stage-1 decision for one run; ``label=None`` when unknown (all ``-inf`` or tie)."""
        scores, path = self.score_run(X, decoder)
        order = np.argsort(scores)[::-1]
        best = scores[order[0]]
        second = scores[order[1]] if len(scores) > 1 else -np.inf
        if not np.isfinite(best):
            return GraphResult(None, scores, float('nan'), path)
        margin = float(best - second) if np.isfinite(second) else float('inf')
        if margin <= TIE_TOLERANCE:
            return GraphResult(None, scores, 0.0, path)
        return GraphResult(str(self.classes_[order[0]]), scores, margin, path)

    def score(self, X: np.ndarray, lengths: Sequence[int] | np.ndarray | None = None,
              decoder: str | None = None) -> np.ndarray:
        """(n_sequences, n_actions) joint log scores of every sequence."""
        X = check_array(X, dtype=np.float64)
        return np.stack([self.score_run(X[sl], decoder)[0]
                         for sl in split_lengths(X.shape[0], lengths)])

    def decode(self, X: np.ndarray, lengths: Sequence[int] | np.ndarray | None = None,
               decoder: str | None = None) -> tuple[float, np.ndarray]:
        """hmmlearn-style decoding: total best log score and the concatenated pose paths.

        Returns:
            ``(log_prob, states)``: sum over sequences of the best action score (``-inf`` if
            any sequence is impossible under every action) and (n_observations,) poses.
        """
        X = check_array(X, dtype=np.float64)
        total, paths = 0.0, []
        for sl in split_lengths(X.shape[0], lengths):
            scores, path = self.score_run(X[sl], decoder)
            total += float(np.max(scores))
            paths.append(path)
        return total, np.concatenate(paths)

    def predict(self, X: np.ndarray, lengths: Sequence[int] | np.ndarray | None = None,
                decoder: str | None = None, unknown: str = 'unknown') -> np.ndarray:
        """Label of every sequence, ``unknown`` where the graph cannot decide."""
        X = check_array(X, dtype=np.float64)
        out = []
        for sl in split_lengths(X.shape[0], lengths):
            res = self.classify_run(X[sl], decoder)
            out.append(unknown if res.label is None else res.label)
        return np.asarray(out, dtype=object)

    # -------------------------------------------------------------- persistence
    def _check_state(self) -> None:
        """Arrays of one pose count, dimension and action count; emission and log caches."""
        k, d = dims(self.means_, 2)
        c = int(np.size(self.classes_))
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ModelError(f'action graph: covariance_type must be one of '
                             f'{COVARIANCE_TYPES}, got {self.covariance_type!r}')
        cov = {'full': (k, d, d), 'diag': (k, d), 'spherical': (k,)}[self.covariance_type]
        check_shapes(self, 'action graph', {
            'means_': (k, d), 'covariances_': cov, 'weights_': (k,), 'classes_': (c,),
            'class_log_prior_': (c,),
            'startprob_': (c, k), 'transmat_': (c, k, k), 'global_startprob_': (k,),
            'global_transmat_': (k, k)})
        self.n_features_in_ = d
        self.em_log_likelihood_ = np.full(c, np.nan)
        self._prepare_emission()
        self._cache_logs()


def _normalise_rows(m: np.ndarray) -> np.ndarray:
    s = m.sum(axis=-1, keepdims=True)
    with np.errstate(invalid='ignore', divide='ignore'):
        out = np.where(s > 0, m / np.where(s > 0, s, 1.0), 0.0)
    return out


def _smooth(p: np.ndarray, eps: float) -> np.ndarray:
    """Replace zeros by ``eps`` and renormalise the last axis (rows of zeros become uniform)."""
    q = np.where(p > 0, p, eps)
    return q / q.sum(axis=-1, keepdims=True)


_DECODE = {
    'global-viterbi': ActionGraph._decode_global,
    'action-viterbi': ActionGraph._decode_action,
    'max-likelihood': ActionGraph._decode_ml,
}

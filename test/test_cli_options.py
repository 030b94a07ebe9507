"""Shared CLI helpers (pure)."""

import numpy as np
import pytest

from mhstp_ros.commands import select_samples
from mhstp_ros.errors import ConfigError
from mhstp_ros.skeleton import Sample, SkeletonSequence

SEQ = SkeletonSequence(np.zeros(1), np.zeros((1, 20, 3)))  # synthetic: only ids matter
SAMPLES = [Sample(f's{i}', label, SEQ, subject=subj)
           for i, (label, subj) in enumerate([('bend', '1'), ('walk', '2'), ('bend', '10')])]


def test_keep_drop_and_no_filter():
    assert [s.sequence_id for s in select_samples(SAMPLES, 'label', ['bend'], option='-x')] \
        == ['s0', 's2']
    assert [s.sequence_id for s in select_samples(SAMPLES, 'label', ['bend'], option='-x',
                                                  exclude=True)] == ['s1']
    assert select_samples(SAMPLES, 'subject', None, option='-x') == SAMPLES


def test_unknown_value_names_the_option_and_what_exists():
    with pytest.raises(ConfigError, match=r"--subjects: \['3'\] not in the dataset "
                                          r'\(have: 1, 2, 10\)'):
        select_samples(SAMPLES, 'subject', ['1', '3'], option='--subjects')

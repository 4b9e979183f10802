"""Tile coding (thesis §3.11.1): tile indices and one-hot positions derived by hand."""
import io
import math

import pytest
import torch

from hcgl_torchrl.blocks import FunctionBlock
from hcgl_torchrl.features import Tiles


def _one_hot(positions, n):
    out = torch.zeros(len(positions), n)
    for row, cols in enumerate(positions):
        out[row, cols] = 1.0
    return out


# Two tilings of 4 x 2 unit tiles over [0, 4] x [0, 2]; the second is shifted by half a tile in both
# dimensions, so its corner is (0.5, 0.5).  Flat index inside a tiling: 2 * k_x + k_y (last dim fastest);
# tiling 1 starts at 8.
POINTS = torch.tensor([[0.25, 0.25],   # t0 (0, 0) -> 0;  t1 (-0.25, -0.25) clamped to (0, 0) -> 8 + 0
                       [1.75, 1.25],   # t0 (1, 1) -> 3;  t1 (1.25, 0.75) -> (1, 0) -> 8 + 2
                       [3.9, 0.6],     # t0 (3, 0) -> 6;  t1 (3.4, 0.1) -> (3, 0) -> 8 + 6
                       [5.0, -1.0],    # outside: t0 (5 -> 3, -1 -> 0) -> 6;  t1 (4.5 -> 3, -1.5 -> 0) -> 14
                       [4.0, 2.0]])    # the high corner: t0 (4 -> 3, 2 -> 1) -> 7;  t1 (3.5, 1.5) -> (3, 1) -> 15
INDICES = [[0, 8], [3, 10], [6, 14], [6, 14], [7, 15]]


def test_two_tilings_with_explicit_offsets():
    tiles = Tiles(low=[0.0, 0.0], high=[4.0, 2.0], n_tiles=[4, 2], offsets=[[0.0, 0.0], [0.5, 0.5]], output="index")
    assert (tiles.n_tilings, tiles.tiles_per_tiling, tiles.n_features, tiles.size, tiles.in_dim) == (2, 8, 16, 16, 2)
    idx = tiles(POINTS)
    assert idx.dtype == torch.int64
    assert idx.tolist() == INDICES
    assert tiles.tile_indices(POINTS)[1].tolist() == [[1, 1], [1, 0]]
    one_hot = Tiles([0.0, 0.0], [4.0, 2.0], [4, 2], offsets=[0.0, 0.5])(POINTS)  # [n_tilings]: same shift per dim
    assert torch.equal(one_hot, _one_hot(INDICES, 16))


def test_generate_uniform_covers_the_box():
    # T = 2, n = 3 over [0, 1]^2: w = 1 / (3 - 1/2) = 0.4; tiling 0 starts at -0.2 (edges -0.2, 0.2, 0.6, 1.0),
    # tiling 1 at 0.0 (edges 0, 0.4, 0.8, 1.2).
    tiles = Tiles.generate(2, 3, [0.0, 0.0], [1.0, 1.0], output="index")
    torch.testing.assert_close(tiles.width, torch.tensor([0.4, 0.4], dtype=torch.float64))
    torch.testing.assert_close(tiles.origins, torch.tensor([[-0.2, -0.2], [0.0, 0.0]], dtype=torch.float64))
    x = torch.tensor([[0.1, 0.5],    # t0 (0.75, 1.75) -> (0, 1) -> 1;   t1 (0.25, 1.25) -> (0, 1) -> 9 + 1
                      [0.9, 0.05],   # t0 (2.75, 0.625) -> (2, 0) -> 6;  t1 (2.25, 0.125) -> (2, 0) -> 9 + 6
                      [0.5, 0.5]])   # t0 (1.75, 1.75) -> (1, 1) -> 4;   t1 (1.25, 1.25) -> 9 + 4
    assert tiles(x).tolist() == [[1, 10], [6, 15], [4, 13]]


def test_generate_odd_shifts():
    # T = 3, n = 2 over [0, 1]^2, uniform=False: shifts (1, 3), v_t = t * (1, 3) mod 3 = (0,0), (1,0), (2,0);
    # w = 1 / (2 - 2/3) = 0.75, start = -2/3 * 0.75 = -0.5, corners -0.5 + v_t / 3 * 0.75.
    tiles = Tiles.generate(3, [2, 2], [0.0, 0.0], [1.0, 1.0], uniform=False)
    torch.testing.assert_close(tiles.offsets, torch.tensor([[0, 0], [1 / 3, 0], [2 / 3, 0]], dtype=torch.float64))
    torch.testing.assert_close(tiles.origins, torch.tensor([[-0.5, -0.5], [-0.25, -0.5], [0.0, -0.5]],
                                                           dtype=torch.float64))
    assert tiles.n_features == 12


def test_single_tiling_over_ship_position_and_heading():
    # 5 x 5 x 8 tiles over (x, y, theta) of the 4-D ship state (thesis §4.3): widths 30, 30, pi/4.
    tiles = Tiles.generate(1, [5, 5, 8], [0.0, 0.0, -math.pi], [150.0, 150.0, math.pi], dims=[0, 1, 2], in_dim=4)
    assert tiles.n_features == 200 and tiles.in_dim == 4
    x = torch.tensor([15.0, 45.0, 0.1, 99.0])  # (0, 1, floor((0.1 + pi) / (pi / 4)) = 4) -> 0 * 40 + 1 * 8 + 4
    out = tiles(x)
    assert out.shape == (200,) and out.sum() == 1 and out[12] == 1
    swapped = Tiles.generate(1, [5, 8], [0.0, -math.pi], [150.0, math.pi], dims=[3, 2], output="index")
    assert swapped(torch.tensor([0.0, 0.0, 0.1, 99.0])).tolist() == [3 * 8 + 4]  # non-contiguous dims


def test_batch_shape_and_dtype():
    tiles = Tiles.generate(3, [4, 5], [-1.0, -1.0], [1.0, 1.0])
    x = torch.rand(2, 7, 2, dtype=torch.float64) * 2 - 1
    out = tiles(x)
    assert out.shape == (2, 7, 60) and out.dtype == torch.float64
    assert torch.equal(out.sum(-1), torch.full((2, 7), 3.0, dtype=torch.float64))
    assert tiles(x.float()).dtype == torch.float32
    assert tiles(torch.zeros(2, 7, 2, dtype=torch.int64)).dtype == torch.get_default_dtype()
    idx = Tiles.generate(3, [4, 5], [-1.0, -1.0], [1.0, 1.0], output="index")(x)
    assert idx.shape == (2, 7, 3) and torch.equal(out.nonzero()[:, -1].view(2, 7, 3), idx)


def test_function_block_and_save_load():
    tiles = Tiles.generate(2, 3, [0.0, 0.0], [1.0, 1.0])
    block = FunctionBlock(tiles, in_dim=tiles.in_dim)
    assert block.dry_run_out_dim([2], torch.float32) == 18
    buf = io.BytesIO()
    torch.save(tiles, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=False)
    x = torch.rand(5, 2)
    assert torch.equal(loaded(x), tiles(x))


@pytest.mark.parametrize("call, name", [
    (lambda: Tiles.generate(0, 3, [0, 0], [1, 1]), "n_tilings"),
    (lambda: Tiles.generate(1.5, 3, [0, 0], [1, 1]), "n_tilings"),
    (lambda: Tiles.generate(2, [3], [0, 0], [1, 1]), "n_tiles"),
    (lambda: Tiles.generate(2, [3, 0], [0, 0], [1, 1]), "n_tiles"),
    (lambda: Tiles.generate(2, 3, [0, 1], [1, 1]), "high must exceed low"),
    (lambda: Tiles.generate(2, 3, [0, 0, 0], [1, 1]), "low and high"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], uniform="yes"), "uniform"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], output="dense"), "output"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], dims=[0]), "dims"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], dims=[1, 1]), "dims"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], dims=[0, 3], in_dim=3), "in_dim"),
    (lambda: Tiles.generate(2, 3, [0, 0], [1, 1], in_dim=3), "in_dim"),
    (lambda: Tiles([0, 0], [1, 1], 3, offsets=[[0, 0, 0]]), "offsets"),
    (lambda: Tiles([0, 0], [1, 1], 3, offsets=[[0, float("nan")]]), "offsets"),
])
def test_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_bad_input_size():
    with pytest.raises(ValueError, match="size 2"):
        Tiles.generate(2, 3, [0, 0], [1, 1])(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="dims"):
        Tiles.generate(1, 3, [0, 0], [1, 1], dims=[0, 2])(torch.zeros(4, 2))

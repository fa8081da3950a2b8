"""Build the ONNX graph: normaliser folded in, the MLP's deterministic action, the clip baked in.

Inputs ``obs`` [B, n] and ``time_step`` [B, 1]; outputs ``actions`` [B, 29] and the reference
``joint_pos``, ``joint_vel`` [B, 29], ``body_pos_w``, ``body_lin_vel_w``, ``body_ang_vel_w`` [B, K, 3],
``body_quat_w`` [B, K, 4] at the time step clamped to the clip. B is 1, or dynamic when asked.
Written with the ``onnx`` package's helpers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
REFERENCE_OUTPUTS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")


@dataclass(frozen=True)
class PolicyWeights:
    """The deterministic actor: obs -> (obs - mean) / std -> hidden layers (ELU) -> linear -> action."""

    obs_mean: np.ndarray
    obs_std: np.ndarray
    kernels: tuple[np.ndarray, ...]  # (in, out) per layer, last one linear
    biases: tuple[np.ndarray, ...]


def weights_from_brax(params) -> PolicyWeights:
    """From brax PPO params (normaliser, policy, value) with obs key 'state'."""
    norm, policy, _ = params
    p = policy["params"]
    hidden = p["MLP_0"]
    names = sorted(hidden, key=lambda k: int(k.split("_")[1]))
    kernels = [np.asarray(hidden[n]["kernel"], np.float32) for n in names] + [
        np.asarray(p["Dense_0"]["kernel"], np.float32)
    ]
    biases = [np.asarray(hidden[n]["bias"], np.float32) for n in names] + [np.asarray(p["Dense_0"]["bias"], np.float32)]
    return PolicyWeights(
        np.asarray(norm.mean["state"], np.float32),
        np.asarray(norm.std["state"], np.float32),
        tuple(kernels),
        tuple(biases),
    )


def numpy_policy(w: PolicyWeights, obs: np.ndarray) -> np.ndarray:
    """The same computation in NumPy (float64), an independent check of the graph."""
    x = (obs.astype(np.float64) - w.obs_mean) / w.obs_std
    for i, (k, b) in enumerate(zip(w.kernels, w.biases)):
        x = x @ k + b
        if i < len(w.kernels) - 1:
            x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))
    return x


def build_model(
    w: PolicyWeights, reference: dict[str, np.ndarray], metadata: dict[str, str], dynamic_batch: bool = False
) -> onnx.ModelProto:
    """``reference``: arrays (T, ...) for REFERENCE_OUTPUTS."""
    batch = "batch" if dynamic_batch else 1
    n_obs = w.obs_mean.shape[0]
    inits = [
        numpy_helper.from_array(w.obs_mean, "obs_mean"),
        numpy_helper.from_array(w.obs_std, "obs_std"),
        numpy_helper.from_array(np.array([0], np.int64), "zero_i64"),
        numpy_helper.from_array(np.array([reference["joint_pos"].shape[0] - 1], np.int64), "last_step"),
    ]
    nodes = [
        helper.make_node("Sub", ["obs", "obs_mean"], ["obs_centred"]),
        helper.make_node("Div", ["obs_centred", "obs_std"], ["x0"]),
    ]
    x = "x0"
    for i, (k, b) in enumerate(zip(w.kernels, w.biases)):
        inits += [numpy_helper.from_array(k, f"W{i}"), numpy_helper.from_array(b, f"b{i}")]
        out = "actions" if i == len(w.kernels) - 1 else f"h{i}"
        lin = out if out == "actions" else f"z{i}"
        nodes.append(helper.make_node("Gemm", [x, f"W{i}", f"b{i}"], [lin]))
        if out != "actions":
            nodes.append(helper.make_node("Elu", [lin], [out], alpha=1.0))
        x = out
    # time step -> clamped integer index -> gather each reference array
    nodes += [
        helper.make_node("Cast", ["time_step"], ["t_i64"], to=TensorProto.INT64),
        helper.make_node("Max", ["t_i64", "zero_i64"], ["t_lo"]),
        helper.make_node("Min", ["t_lo", "last_step"], ["t_clamped"]),
        helper.make_node("Squeeze", ["t_clamped", "axis_1"], ["t_index"]),
    ]
    inits.append(numpy_helper.from_array(np.array([1], np.int64), "axis_1"))
    outputs = [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [batch, w.kernels[-1].shape[1]])]
    for name in REFERENCE_OUTPUTS:
        arr = np.asarray(reference[name], np.float32)
        inits.append(numpy_helper.from_array(arr, f"ref_{name}"))
        nodes.append(helper.make_node("Gather", [f"ref_{name}", "t_index"], [name], axis=0))
        outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [batch, *arr.shape[1:]]))
    graph = helper.make_graph(
        nodes,
        "egohtr_rl_policy",
        [
            helper.make_tensor_value_info("obs", TensorProto.FLOAT, [batch, n_obs]),
            helper.make_tensor_value_info("time_step", TensorProto.FLOAT, [batch, 1]),
        ],
        outputs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="egohtr-rl")
    model.ir_version = 8
    helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    return model

"""Every paper-vs-official-code choice the models make, in one place (docs/models.md, Paper vs code; the official code is chahuja/mix-stage, src/).

Each entry names the models it concerns and the paper's and the official code's behaviour. For an entry that
is a model setting (``SETTINGS``), the default is the field's default in the model's config
(pats/models/config.py): the paper's value, or the official code's (``chahuja/mix-stage`` @ 08af585) where the
paper is silent. The other entries are fixed behaviour and say which one the toolkit has (``"default"``).
``build(name, official=True)`` switches every setting to the code's value.
"""

from __future__ import annotations

from typing import Any

CHOICES: dict[str, dict[str, Any]] = {
    "mixture": {
        "models": ["mixstage", "stage", "cmixgan"],
        "paper": "onehot",  # paper Sec. 4.1: phi one-hot from k-means in training, only G_m updated
        "code": "soft",  # phi = softmax(H(Z)) in training too; L_rec also trains H
        "note": "Inference always uses phi = softmax(H(Z)). L_mix trains H in both modes. The D step's fakes "
        "use the training-time phi too (one-hot or soft), the output the G step's adversarial term is "
        "computed on.",
    },
    "joint": {
        "models": ["mixstage", "stage", "cmixgan"],
        "paper": "loss",  # Eq. 4: an extra L1 term on G(Z_p->p) every G step, weight 1
        "code": "curriculum",  # paper Eq. 4 (L_joint), the official trainer's curriculum: p(pose path) falls 1 -> 0 over `curriculum_steps` G steps
        "note": "curriculum_steps (default 1000) sets the curriculum length.",
    },
    "gan": {
        "models": ["mixstage", "stage", "cmixgan", "s2g"],
        "paper": "log",  # Eq. 7 log-likelihood GAN (BCE on logits; non-saturating G loss)
        "code": "l1",  # paper Eq. 7, the official src/model/gan.py: L1 distance of raw D scores to 1/0 targets
        "note": "s2g: paper says S2G was replicated -> its TF original uses 'lsgan'; the mix-stage port uses 'l1'.",
    },
    "gan_lambda": {
        "models": ["mixstage", "stage", "cmixgan", "s2g"],
        "paper": "constant",  # lambda_gan = lambda_D = 1
        "code": "ramp",  # the official LambdaScheduler (chahuja/pycasper torchUtils.py): +0.1 every 301 iterations from 1 to 2
    },
    "d_input": {
        "models": ["mixstage", "stage", "cmixgan"],
        "paper": "pose",  # paper Sec. 4.4: D classifies poses
        "code": "velocity",  # D sees frame differences (as in S2G)
        "note": "s2g always uses velocity (both the TF original and the port).",
    },
    "d_schedule": {
        "models": ["mixstage", "stage", "cmixgan", "s2g"],
        "paper": None,  # not stated
        "code": "coin",  # the official src/model/gan.py: each iteration is a D step with p = 0.5, else a G step
        "note": "'alternate' (a D step then a G step per train_step) is S2G-TF's and MUNIT's schedule; s2g defaults to it.",
    },
    "style_train": {
        "models": ["mixstage", "stage"],
        "paper": "predicted",  # Z = [E(X), argmax E_p^s(Y) (x) S]: paper and code agree
        "code": "predicted",
        "note": "'true' uses S[ID] in training (not in either source).",
    },
    "lambda_id": {
        "models": ["mixstage", "stage"],
        "paper": 0.1,  # lambda_id * E over {Y, Y_hat}; the weight value comes from the code
        "code": 0.1,  # 0.1 * CE_in + 0.1 * CE_out
        "note": "Both terms weighted lambda_id (the code's sum, not the paper's expectation).",
    },
    "d_step_generator_mode": {
        "models": ["mixstage", "stage", "cmixgan", "s2g"],
        "paper": None,
        "code": "eval",  # G runs in eval() under no_grad in the D step (BN running stats)
        "default": "eval",
    },
    "precision": {
        "models": "all",
        "paper": None,
        "code": "float64",
        "default": "float32",
        "note": "Deliberate deviation: the toolkit runs float32 (about 2x faster on CPU).",
    },
    "unused_modules": {
        "models": ["mixstage", "stage"],
        "paper": None,
        "code": "instantiated",  # text encoder, style_dec, smoothen, ...: 4.81 M unused parameters
        "default": "omitted",
        "note": "Parameter counts quoted/tested are the inference path (docs/models.md, Speed).",
    },
    "audio_layer8": {
        "models": ["mixstage", "stage", "cmixgan", "s2g"],
        "paper": None,
        "code": "wide",  # the official AudioEncoder, src/model/layers.py: (3, 8) kernel, padding (1, 3): 7 columns, BN + LReLU, bilinear resize to (T, 1)
        "note": "'narrow' = padding (1, 0), only the centre column that the resize samples. Same output as 'wide' "
        "in eval mode (same weights and running statistics); different in training, where BN takes its "
        "batch statistics over 7 frequency columns ('wide') or 1 ('narrow'). Same weight shapes.",
    },
    "classifier_final_activation": {
        "models": ["classifier"],
        "paper": None,
        "code": True,  # logits pass through BN + ReLU (non-negative)
    },
    "munit_adaptation": {
        "models": ["munit"],
        "paper": "1-D convs, MUNIT's losses retained (no details)",
        "code": None,  # not released
        "default": "ours (pats/models/munit.py docstring)",
        "note": "Paired L1 audio->pose term (weight 10) added: an assumption, MUNIT is unpaired. Not comparable "
        "to the paper's MUNIT columns (paper Sec. 5.1).",
    },
    "cmixgan_M": {
        "models": ["cmixgan"],
        "paper": None,  # not stated
        "code": None,  # not released
        "note": "Assumed equal to Mix-StAGE's M (paper Sec. 5.1 does not say).",
    },
}


def official(model: str) -> dict[str, Any]:
    """The settings that reproduce the official code for ``model``."""
    out = {}
    for key, c in CHOICES.items():
        ms = c["models"]
        if (ms == "all" or model in ms) and key in SETTINGS:
            out[key] = c["code"]
    return out


# the CHOICES keys that are model settings switched by official=True
SETTINGS = (
    "mixture",
    "joint",
    "gan",
    "gan_lambda",
    "d_input",
    "d_schedule",
    "style_train",
    "lambda_id",
    "audio_layer8",
)

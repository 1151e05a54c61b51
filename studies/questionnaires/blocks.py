"""Ready questionnaire blocks a protocol names (`block = "godspeed"`), with their published sources.

- `godspeed`: the Godspeed series, Bartneck, Kulic, Croft & Zoghbi (2009), "Measurement instruments for
  the anthropomorphism, animacy, likeability, perceived intelligence, and perceived safety of robots",
  International Journal of Social Robotics 1:71-81 (doi:10.1007/s12369-008-0001-3): five 5-point
  semantic-differential scales, 24 items, the item anchor pairs of the paper's appendix. Godspeed I-IV ask
  for the participant's impression of the robot, V for their emotional state. A protocol may take some
  of the five (`scales = [...]`). The paper's appendix names each scale; shown to participants it keeps
  the two instructions and leaves the scale names out.
- `nasa_tlx`: NASA Task Load Index, Hart & Staveland (1988), "Development of NASA-TLX (Task Load Index):
  Results of empirical and theoretical research", in Hancock & Meshkati (eds.), Human Mental Workload,
  Advances in Psychology 52:139-183, North-Holland: six subscales rated 0-100 in steps of 5 (the
  21-gradation scale), each question as on NASA's TLX rating form with its end anchors (Very Low / Very
  High; Performance: Perfect / Failure), the paper's rating scale definition as its hint. The pairwise
  weighting is not asked: the report gives the unweighted mean ("Raw TLX").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from studies.questionnaires.items import Item

GODSPEED_SOURCE = (
    "Godspeed series: Bartneck, Kulic, Croft & Zoghbi (2009), Int J Soc Robotics 1:71-81, doi:10.1007/s12369-008-0001-3"
)
NASA_TLX_SOURCE = (
    "NASA-TLX: Hart & Staveland (1988), Development of NASA-TLX (Task Load Index), Advances in Psychology 52:139-183"
)
GODSPEED_IMPRESSION = "Please rate your impression of the robot on these scales:"
GODSPEED_EMOTION = "Please rate your emotional state on these scales:"

# scale -> its anchor pairs (1 = the left word, 5 = the right word), in the paper's order
GODSPEED: dict[str, tuple[tuple[str, str], ...]] = {
    "anthropomorphism": (("Fake", "Natural"), ("Machinelike", "Humanlike"), ("Unconscious", "Conscious"),
                         ("Artificial", "Lifelike"), ("Moving rigidly", "Moving elegantly")),
    "animacy": (("Dead", "Alive"), ("Stagnant", "Lively"), ("Mechanical", "Organic"), ("Artificial", "Lifelike"),
                ("Inert", "Interactive"), ("Apathetic", "Responsive")),
    "likeability": (("Dislike", "Like"), ("Unfriendly", "Friendly"), ("Unkind", "Kind"), ("Unpleasant", "Pleasant"),
                    ("Awful", "Nice")),
    "perceived_intelligence": (("Incompetent", "Competent"), ("Ignorant", "Knowledgeable"),
                               ("Irresponsible", "Responsible"), ("Unintelligent", "Intelligent"),
                               ("Foolish", "Sensible")),
    "perceived_safety": (("Anxious", "Relaxed"), ("Agitated", "Calm"), ("Quiescent", "Surprised")),
}  # fmt: skip

# subscale -> (its name, the rating form's question, (low anchor, high anchor), the 1988 paper's definition)
NASA_TLX: dict[str, tuple[str, str, tuple[str, str], str]] = {
    "mental": ("Mental Demand", "How mentally demanding was the task?", ("Very Low", "Very High"),
               "How much mental and perceptual activity was required (e.g., thinking, deciding, calculating, "
               "remembering, looking, searching, etc.)? Was the task easy or demanding, simple or complex, "
               "exacting or forgiving?"),
    "physical": ("Physical Demand", "How physically demanding was the task?", ("Very Low", "Very High"),
                 "How much physical activity was required (e.g., pushing, pulling, turning, controlling, "
                 "activating, etc.)? Was the task easy or demanding, slow or brisk, slack or strenuous, restful "
                 "or laborious?"),
    "temporal": ("Temporal Demand", "How hurried or rushed was the pace of the task?", ("Very Low", "Very High"),
                 "How much time pressure did you feel due to the rate or pace at which the tasks or task "
                 "elements occurred? Was the pace slow and leisurely or rapid and frantic?"),
    "performance": ("Performance", "How successful were you in accomplishing what you were asked to do?",
                    ("Perfect", "Failure"),
                    "How successful do you think you were in accomplishing the goals of the task set by the "
                    "experimenter (or yourself)? How satisfied were you with your performance in accomplishing "
                    "these goals?"),
    "effort": ("Effort", "How hard did you have to work to accomplish your level of performance?",
               ("Very Low", "Very High"),
               "How hard did you have to work (mentally and physically) to accomplish your level of performance?"),
    "frustration": ("Frustration", "How insecure, discouraged, irritated, stressed, and annoyed were you?",
                    ("Very Low", "Very High"),
                    "How insecure, discouraged, irritated, stressed and annoyed versus secure, gratified, "
                    "content, relaxed and complacent did you feel during the task?"),
}  # fmt: skip


def godspeed(scales: Sequence[str] = ()) -> tuple[Item, ...]:
    """The Godspeed items of `scales` (all five by default), ids `<scale>_<k>` from 1, 5-point, 1 = left word."""
    items = []
    for scale in scales or GODSPEED:
        for k, (low, high) in enumerate(GODSPEED[scale], 1):
            items.append(Item(f"{scale}_{k}", "likert", f"{low} – {high}", points=5, anchors=(low, high), scale=scale))
    return tuple(items)


def nasa_tlx(scales: Sequence[str] = ()) -> tuple[Item, ...]:
    """The NASA-TLX subscales (all six by default), ids as NASA_TLX's keys, 0-100 in steps of 5."""
    return tuple(
        Item(key, "scale", f"{name}: {question}", minimum=0, maximum=100, step=5, anchors=anchors, scale=key, hint=hint)
        for key in scales or NASA_TLX
        for name, question, anchors, hint in [NASA_TLX[key]]
    )


# name -> (its items from the chosen sub-scales, the sub-scales, default title, instruction, source)
BLOCKS: dict[str, tuple[Callable[[Sequence[str]], tuple[Item, ...]], tuple[str, ...], str, str, str]] = {
    "godspeed": (godspeed, tuple(GODSPEED), "Your impression of the robot", GODSPEED_IMPRESSION, GODSPEED_SOURCE),
    "nasa_tlx": (nasa_tlx, tuple(NASA_TLX), "How demanding was the task?",
                 "Mark each scale at the point that matches your experience of the task you have just done.",
                 NASA_TLX_SOURCE),
}  # fmt: skip


def instruction_before(item: Item, previous: Item | None) -> str:
    """The instruction shown before `item` within a block: Godspeed V asks for the emotional state."""
    if item.scale == "perceived_safety" and previous is not None and previous.scale != "perceived_safety":
        return GODSPEED_EMOTION
    return ""

"""The transition rule: from two consecutive contact sets to the priority table of the posture solver.

For a transition Ci -> Ci+1 (sets of contact link names):

- support  Csup = Ci ∩ Ci+1 — the links that stay in contact and must not slide;
- added    Ci+1 − Ci, removed  Ci − Ci+1;
- reference link: the support the posture tasks are expressed relative to.
  Rule: the first link of Csup in the configured ``reference_order``.  The
  default order puts the feet first (a sole is a 6D contact, so the reference
  frame's orientation is pinned too, not only its position), then knees,
  elbows and hands — legs before arms, proximal before distal inside the
  arms; right before left, as the thesis's own example (RFoot).  Empty Csup
  gives no reference (None).
- priority table: the contacts of Ci+1 grouped by kinematic chain; a chain's
  dominant contact is its highest by precedence (proximal first: arms
  shoulder > elbow > hand, legs hip > knee > foot).  A chain whose dominant
  contact is a support is *high* (hard priority level 1), a chain whose
  dominant contact is new is *low* (level 2).  The other contacts of a chain
  ride with their dominant one, in its level, as soft tasks: each contact's
  weight is its precedence weight divided by the dominant's (elbow 1.0 and
  hand 0.1 give the hand 0.1 beside its elbow; a lone hand weighs 1.0).

The first stage C0 has no transition into it; it is treated as C0 -> C0
(every contact a support, everything high), so it too has a reference link.
These reproduce the thesis's Tables 4.1–4.3.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcplan.config import PROJECT_ROOT, load_yaml
from mcplan.errors import ConfigError
from schemas import LINKS

# The model's contact links, chains and precedence (owned by models/).
MODEL_CONTACTS = PROJECT_ROOT / "models" / "coman" / "contacts.yaml"


@dataclass(frozen=True)
class ChainTable:
    """Kinematic chains of the contact links and their precedence.

    ``chains`` maps a chain name to its contact links, highest precedence
    (most proximal) first; ``weights`` gives each link's soft weight.
    """

    chains: dict[str, tuple[str, ...]]
    weights: dict[str, float]
    chain_of: dict[str, str] = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "chain_of", {link: name for name, links in self.chains.items() for link in links})

    def rank(self, link: str) -> int:
        """0 for the most proximal link of its chain (highest precedence)."""
        return self.chains[self.chain_of[link]].index(link)


def chain_table(chains: dict, weights: dict, *, source: str) -> ChainTable:
    """Check and build a ChainTable: every contact link in exactly one chain, every weight positive."""
    if not isinstance(chains, dict) or not isinstance(weights, dict):
        raise ConfigError("'chains' and 'weights' must be mappings", file=source)
    seen: dict[str, str] = {}
    for name, links in chains.items():
        if not isinstance(links, (list, tuple)) or not links:
            raise ConfigError(f"chain '{name}' must list its contact links, proximal first", file=source)
        for link in links:
            if link not in LINKS:
                raise ConfigError(f"chain '{name}': unknown link '{link}' (links: {', '.join(LINKS)})", file=source)
            if link in seen:
                raise ConfigError(f"link '{link}' is in chains '{seen[link]}' and '{name}'", file=source)
            seen[link] = name
    missing = [link for link in LINKS if link not in seen]
    if missing:
        raise ConfigError(f"links in no chain: {', '.join(missing)}", file=source)
    for link in LINKS:
        value = weights.get(link)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
            raise ConfigError(f"soft weight of '{link}' must be a positive number, got {value!r}", file=source)
    return ChainTable({name: tuple(links) for name, links in chains.items()},
                      {link: float(weights[link]) for link in LINKS})


def load_chain_table(path: Path = MODEL_CONTACTS) -> ChainTable:
    """The chain table from the model's contact description (models/coman/contacts.yaml).

    That file lists each chain's levels trunk first (``chains: {left_arm:
    [shoulder, elbow, hand]}``) and, per contact link, its ``chain``, ``level``
    and soft ``weight``.  A missing file or key is an error, never a default.
    """
    path = Path(path)
    data = load_yaml(path)
    levels, links = data.get("chains"), data.get("contact_links")
    if not isinstance(levels, dict) or not isinstance(links, dict):
        raise ConfigError("expected mappings 'chains' and 'contact_links'", file=path)
    chains: dict[str, list[tuple[int, str]]] = {}
    weights = {}
    for link, entry in links.items():
        if not isinstance(entry, dict) or entry.get("chain") not in levels \
                or entry.get("level") not in levels[entry.get("chain")]:
            raise ConfigError(f"contact link '{link}': needs a known 'chain' and one of its 'level's", file=path)
        rank = list(levels[entry["chain"]]).index(entry["level"])
        chains.setdefault(entry["chain"], []).append((rank, link))
        weights[link] = entry.get("weight")
    ordered_chains = {name: [link for _rank, link in sorted(members)] for name, members in chains.items()}
    return chain_table(ordered_chains, weights, source=str(path))


@dataclass(frozen=True)
class Transition:
    """What the posture solver needs to know about entering one contact set."""

    contacts: tuple[str, ...]          # Ci+1, in LINKS order
    support: tuple[str, ...]           # Csup = Ci ∩ Ci+1
    added: tuple[str, ...]
    removed: tuple[str, ...]
    reference_link: str | None
    high: tuple[str, ...]              # dominant contacts of the chains held by a support
    low: tuple[str, ...]               # dominant contacts of the chains reaching a new contact
    dominant: tuple[str, ...]          # per contact of Ci+1: the dominant contact of its chain
    weights: tuple[float, ...]         # per contact of Ci+1: soft weight relative to its dominant


def ordered(links) -> tuple[str, ...]:
    """Links in the canonical LINKS order (deterministic output, whatever the input order)."""
    links = set(links)
    unknown = links - set(LINKS)
    if unknown:
        raise ValueError(f"unknown links {sorted(unknown)}")
    return tuple(link for link in LINKS if link in links)


def reference_link(support, reference_order) -> str | None:
    for link in reference_order:
        if link in support:
            return link
    leftover = ordered(support)
    return leftover[0] if leftover else None


def dominant_contacts(contacts, table: ChainTable) -> dict[str, str]:
    """Chain name -> its dominant contact, for the chains with at least one contact."""
    best: dict[str, str] = {}
    for link in contacts:
        chain = table.chain_of[link]
        if chain not in best or table.rank(link) < table.rank(best[chain]):
            best[chain] = link
    return best


def transition(previous, current, table: ChainTable, reference_order) -> Transition:
    """The transition ``previous`` -> ``current`` (pass previous=current for the first stage)."""
    prev, curr = set(previous), set(current)
    support = prev & curr
    dominants = dominant_contacts(curr, table)
    high = [d for d in dominants.values() if d in support]
    low = [d for d in dominants.values() if d not in support]
    contacts = ordered(curr)
    dominant_of = tuple(dominants[table.chain_of[link]] for link in contacts)
    weights = tuple(table.weights[link] / table.weights[dom] for link, dom in zip(contacts, dominant_of))
    return Transition(contacts=contacts, support=ordered(support), added=ordered(curr - prev),
                      removed=ordered(prev - curr), reference_link=reference_link(support, reference_order),
                      high=ordered(high), low=ordered(low), dominant=dominant_of, weights=weights)


def transitions(sequence, table: ChainTable, reference_order) -> list[Transition]:
    """One Transition per contact set of ``sequence``; the first is entered from itself."""
    out = []
    for i, current in enumerate(sequence):
        previous = sequence[i - 1] if i else current
        out.append(transition(previous, current, table, reference_order))
    return out

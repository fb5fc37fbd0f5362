"""A subject answering a whole session on the rating page, in headless Chromium (Selenium).

    python web_rating.py URL ANSWERS

ANSWERS is JSON: {"ratings": {CONDITION: {ITEM: VALUE}}, "choice": CONDITION, "comment": TEXT};
with "default": VALUE instead of "ratings", every item is rated VALUE, and without "choice" the
first option is chosen (a walk-through of any protocol).
In the first block it rated, before answering, it posts an out-of-scale answer through the
page's own code and keeps the refusal the page shows; after the block's first answer it reloads
the page and keeps which items the page still asks. It prints one JSON line: the refusal, the
items asked after the reload (and those shown as answered), and the blocks it rated.
"""

import json
import sys
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

url, answers = sys.argv[1], json.loads(sys.argv[2])

options = webdriver.ChromeOptions()
for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"):
    options.add_argument(arg)
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
wait = WebDriverWait(driver, 60, poll_frequency=0.1)


def kind():
    return driver.find_element(By.ID, "kind").get_attribute("textContent")


def status():
    return driver.find_element(By.ID, "status").get_attribute("textContent")


def asked_items():
    return [s.get_attribute("data-item") for s in driver.find_elements(By.CSS_SELECTOR, "section.item")]


def wait_status(prefix, before):
    """Wait until the page's status line changes from `before` and starts with `prefix`."""
    wait.until(lambda d: status() != before and status().startswith(prefix))
    return status()


report = {"refusal": None, "after_reload": None, "answered_after_reload": None, "blocks": []}
try:
    driver.get(url)
    deadline = time.time() + 600
    while time.time() < deadline:
        wait.until(lambda d: kind() in ("ratings", "choice", "comment", "done"))
        k = kind()
        if k == "done":
            break
        if k == "ratings":
            main = driver.find_element(By.ID, "main")
            block = int(main.get_attribute("data-block"))
            condition = main.get_attribute("data-condition")
            want = answers.get("ratings", {}).get(condition) or {}
            first_block = not report["blocks"]
            if first_block:
                item = asked_items()[0]
                before = status()
                driver.execute_script(
                    "return window.thirdarm.send({kind: 'rating', item: arguments[0], value: 99});", item)
                report["refusal"] = wait_status("Not saved", before)
            for n, item in enumerate(list(asked_items())):
                value = want.get(item, answers.get("default"))
                button = driver.find_element(
                    By.CSS_SELECTOR, f'button[data-item="{item}"][data-value="{value}"]')
                before = status()
                button.click()
                wait_status("Saved", before)
                if first_block and n == 0:
                    driver.refresh()
                    wait.until(lambda d: kind() == "ratings")
                    report["after_reload"] = asked_items()
                    report["answered_after_reload"] = driver.find_element(
                        By.ID, "answered").get_attribute("textContent")
            report["blocks"].append([block, condition])
            wait.until(lambda d: kind() != "ratings"
                       or driver.find_element(By.ID, "main").get_attribute("data-block") != str(block))
        elif k == "choice":
            before = status()
            choice = answers.get("choice")
            selector = f'button[data-choice="{choice}"]' if choice else "button[data-choice]"
            driver.find_element(By.CSS_SELECTOR, selector).click()
            wait_status("Saved", before)
            wait.until(lambda d: kind() != "choice")
        elif k == "comment":
            driver.find_element(By.ID, "comment").send_keys(answers["comment"])
            before = status()
            driver.find_element(By.ID, "send-comment").click()
            wait_status("Saved", before)
            break
finally:
    driver.quit()
print(json.dumps(report), flush=True)
